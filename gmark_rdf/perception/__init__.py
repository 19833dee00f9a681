"""Perception models applied to ground truth: what a CAV's detector would report.

Shared by the simulator (``gmark_rdf.sim``) and the real-kit adapters
(``gmark_rdf.scene.adapters``), which both turn ground-truth boxes into per-CAV detections; it
depends on neither.
"""
