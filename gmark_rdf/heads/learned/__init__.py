"""Learned heads: scikit-learn models over ψ(h) and the question, stored as JSON (no pickle).

    forest.py      gradient-boosted trees as data (export from scikit-learn, numpy evaluator)
"""
