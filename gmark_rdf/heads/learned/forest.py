"""Gradient-boosted trees as plain data: exported from scikit-learn, evaluated with numpy.

The heads are scikit-learn ``HistGradientBoostingClassifier`` / ``...Regressor`` models. A model
file must not be a pickle (it could run code when loaded), and answering a scene has a budget of
milliseconds, so a fitted ensemble is exported to this JSON-able structure and evaluated here
without scikit-learn: every tree is a table of nodes (feature, threshold, children, leaf value),
all trees are padded to one node count and traversed together, level by level, as arrays. The
export is checked against scikit-learn's own ``predict`` / ``predict_proba`` on the training rows
the moment it is made (``from_sklearn`` raises if they differ), so a change of scikit-learn's
internals cannot slip through silently.

Semantics are scikit-learn's: at a split, a feature value ``<= threshold`` goes left, NaN goes
where the split sent missing values in training; raw score = baseline + Σ leaf values (leaf
values already carry the learning rate); probabilities by the logistic (binary) or softmax.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property
from typing import Any, Literal

import numpy as np

from gmark_rdf.scene.model import FloatArray

Kind = Literal["binary", "multiclass", "regression"]


@dataclass(frozen=True, kw_only=True)
class TreeEnsemble:
    """T trees (T = iterations × outputs); arrays (T, M) of M padded nodes each."""

    kind: Kind
    n_outputs: int  # 1 for binary / regression, the number of classes for multiclass
    baseline: tuple[float, ...]  # (n_outputs,) raw score before any tree
    feature: np.ndarray  # (T, M) int: feature column of each split
    threshold: np.ndarray  # (T, M) float
    missing_left: np.ndarray  # (T, M) bool
    left: np.ndarray  # (T, M) int
    right: np.ndarray  # (T, M) int
    is_leaf: np.ndarray  # (T, M) bool (padding nodes are leaves)
    value: np.ndarray  # (T, M) float
    depth: int  # levels to traverse
    size: np.ndarray  # (T,) real node count of each tree (the rest is padding)
    classes: tuple[int, ...] = ()  # class labels of the outputs (classifiers)

    @property
    def n_trees(self) -> int:
        return int(self.feature.shape[0])

    def raw(self, x: FloatArray) -> FloatArray:
        """(N, n_outputs) raw scores of the rows of ``x`` (N, F)."""
        x = np.asarray(x, dtype=np.float64)
        n = len(x)
        out = np.tile(np.asarray(self.baseline, dtype=np.float64), (n, 1))
        if n == 0 or self.n_trees == 0:
            return out
        feature, threshold, missing_right, child, value, roots = self._flat
        # flat node ids t * M + node: one take per array and level, on all rows and trees at once;
        # a leaf is its own child, so a row that reached one stays there
        node = np.tile(roots, n)  # (N * T,)
        base = np.repeat(np.arange(n) * x.shape[1], self.n_trees)
        flat_x = x.ravel()
        nan_x = np.isnan(flat_x)
        has_nan = bool(nan_x.any())
        for _ in range(self.depth):
            at = base + feature.take(node)
            go_right = flat_x.take(at) > threshold.take(node)  # NaN: False, then as trained
            if has_nan:
                nan = nan_x.take(at)
                if nan.any():
                    go_right = np.where(nan, missing_right.take(node), go_right)
            node = child.take(2 * node + go_right)
        out += value.take(node).reshape(n, -1, self.n_outputs).sum(axis=1)
        return out

    @cached_property
    def _flat(self) -> tuple[np.ndarray, ...]:
        """The node arrays flattened, with flat ids t * M + node (computed once per ensemble):
        feature, threshold, missing values go right, children (2 t M + 2 node + went right; a
        leaf's both are itself), value, roots."""
        m = self.feature.shape[1]
        offset = np.arange(self.n_trees)[:, None] * m
        own = np.arange(self.n_trees * m).reshape(self.n_trees, m)
        left = np.where(self.is_leaf, own, self.left + offset)
        right = np.where(self.is_leaf, own, self.right + offset)
        return (
            self.feature.ravel(),
            self.threshold.ravel(),
            ~self.missing_left.ravel(),
            np.stack([left.ravel(), right.ravel()], axis=1).ravel(),
            self.value.ravel(),
            np.arange(self.n_trees) * m,
        )

    def predict_proba(self, x: FloatArray) -> FloatArray:
        """(N, n_classes) class probabilities (binary: columns for classes 0 and 1)."""
        r = self.raw(x)
        if self.kind == "binary":
            p = 1.0 / (1.0 + np.exp(-r[:, 0]))
            out: FloatArray = np.stack([1.0 - p, p], axis=1)
            return out
        if self.kind == "multiclass":
            e = np.exp(r - r.max(axis=1, keepdims=True))
            prob: FloatArray = e / e.sum(axis=1, keepdims=True)
            return prob
        raise TypeError("predict_proba needs a classifier")

    def predict(self, x: FloatArray) -> FloatArray:
        """Regression values (N,), or the most probable class label (N,) of a classifier."""
        if self.kind == "regression":
            values: FloatArray = self.raw(x)[:, 0]
            return values
        labels = np.asarray(self.classes if self.classes else range(2), dtype=np.float64)
        picked: FloatArray = labels[self.predict_proba(x).argmax(axis=1)]
        return picked

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON data; only real nodes are written (padding is rebuilt on load)."""
        trees = []
        for k in range(self.n_trees):
            m = int(self.size[k])
            leaf = self.is_leaf[k, :m]
            # what a node does not use is written as 0: a leaf's split, a split's value
            trees.append(
                {
                    "feature": np.where(leaf, 0, self.feature[k, :m]).tolist(),
                    "threshold": [
                        0 if lf else float(v)
                        for v, lf in zip(self.threshold[k, :m], leaf, strict=True)
                    ],
                    "missing_left": np.where(leaf, 0, self.missing_left[k, :m])
                    .astype(int)
                    .tolist(),
                    "left": np.where(leaf, 0, self.left[k, :m]).tolist(),
                    "right": np.where(leaf, 0, self.right[k, :m]).tolist(),
                    "leaf": leaf.astype(int).tolist(),
                    "value": [
                        float(v) if lf else 0 for v, lf in zip(self.value[k, :m], leaf, strict=True)
                    ],
                }
            )
        return {
            "kind": self.kind,
            "n_outputs": self.n_outputs,
            "baseline": [float(b) for b in self.baseline],
            "classes": list(self.classes),
            "depth": self.depth,
            "trees": trees,
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> TreeEnsemble:
        trees = d["trees"]
        return _padded(
            kind=d["kind"],
            n_outputs=int(d["n_outputs"]),
            baseline=tuple(float(b) for b in d["baseline"]),
            classes=tuple(int(c) for c in d.get("classes", ())),
            depth=int(d["depth"]),
            trees=[
                (
                    np.asarray(t["feature"], np.int64),
                    np.asarray(t["threshold"], np.float64),
                    np.asarray(t["missing_left"], bool),
                    np.asarray(t["left"], np.int64),
                    np.asarray(t["right"], np.int64),
                    np.asarray(t["leaf"], bool),
                    np.asarray(t["value"], np.float64),
                )
                for t in trees
            ],
        )


def _padded(
    *,
    kind: Kind,
    n_outputs: int,
    baseline: tuple[float, ...],
    classes: tuple[int, ...],
    depth: int,
    trees: Sequence[tuple[np.ndarray, ...]],
) -> TreeEnsemble:
    m = max((len(t[0]) for t in trees), default=1)
    n = len(trees)
    feature = np.zeros((n, m), np.int64)
    threshold = np.zeros((n, m))
    missing = np.zeros((n, m), bool)
    left = np.zeros((n, m), np.int64)
    right = np.zeros((n, m), np.int64)
    leaf = np.ones((n, m), bool)
    value = np.zeros((n, m))
    size = np.zeros(n, np.int64)
    for k, (f, thr, ml, lt, rt, lf, val) in enumerate(trees):
        s = len(f)
        feature[k, :s], threshold[k, :s], missing[k, :s] = f, thr, ml
        left[k, :s], right[k, :s], leaf[k, :s], value[k, :s] = lt, rt, lf, val
        size[k] = s
    return TreeEnsemble(
        kind=kind,
        n_outputs=n_outputs,
        baseline=baseline,
        feature=feature,
        threshold=threshold,
        missing_left=missing,
        left=left,
        right=right,
        is_leaf=leaf,
        value=value,
        depth=depth,
        size=size,
        classes=classes,
    )


def constant_classifier(label: int) -> TreeEnsemble:
    """A classifier without trees that always answers ``label`` (training data of one class)."""
    return _padded(
        kind="multiclass", n_outputs=1, baseline=(0.0,), classes=(int(label),), depth=0, trees=[]
    )


def fit_classifier(est: Any, x: FloatArray, y: np.ndarray) -> TreeEnsemble:
    """Fit a scikit-learn ``HistGradientBoostingClassifier`` and export it; a single class in
    ``y`` gives the constant classifier (scikit-learn refuses to fit one)."""
    labels = np.unique(y)
    if len(labels) < 2:
        return constant_classifier(int(labels[0]) if len(labels) else 0)
    return from_sklearn(est.fit(x, y), x[:2000])


def from_sklearn(est: Any, x_check: FloatArray) -> TreeEnsemble:
    """Export a fitted ``HistGradientBoosting*`` model; raises ``ValueError`` if the export does
    not reproduce scikit-learn's predictions on ``x_check``."""
    predictors = est._predictors  # list (iterations) of lists (outputs) of TreePredictor
    trees = []
    depth = 0
    for per_iteration in predictors:
        for p in per_iteration:
            nodes = p.nodes
            if nodes["is_categorical"].any():
                raise ValueError("categorical splits are not supported by the JSON export")
            trees.append(
                (
                    nodes["feature_idx"].astype(np.int64),
                    nodes["num_threshold"].astype(np.float64),
                    nodes["missing_go_to_left"].astype(bool),
                    nodes["left"].astype(np.int64),
                    nodes["right"].astype(np.int64),
                    nodes["is_leaf"].astype(bool),
                    nodes["value"].astype(np.float64),
                )
            )
            depth = max(depth, int(nodes["depth"].max()))
    n_outputs = int(est.n_trees_per_iteration_)
    baseline = tuple(float(b) for b in np.asarray(est._baseline_prediction).ravel())
    if hasattr(est, "classes_"):
        classes = tuple(int(c) for c in est.classes_)
        kind: Kind = "binary" if len(classes) == 2 else "multiclass"
    else:
        classes, kind = (), "regression"
    ens = _padded(
        kind=kind, n_outputs=n_outputs, baseline=baseline, classes=classes, depth=depth, trees=trees
    )
    x = np.asarray(x_check, dtype=np.float64)
    ours = ens.predict_proba(x) if kind != "regression" else ens.predict(x)
    theirs = est.predict_proba(x) if kind != "regression" else est.predict(x)
    if not np.allclose(ours, theirs, rtol=1e-9, atol=1e-12):
        raise ValueError(
            "the exported trees do not reproduce scikit-learn's predictions (max difference "
            f"{np.max(np.abs(ours - theirs)):.3g}); scikit-learn's tree internals may have changed"
        )
    return ens
