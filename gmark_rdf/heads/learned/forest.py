"""Gradient-boosted trees as plain data: exported from scikit-learn, evaluated with numpy.

The heads are scikit-learn ``HistGradientBoostingClassifier`` / ``...Regressor`` models. A model
file must not be a pickle (it could run code when loaded), and answering a scene has a budget of
milliseconds, so a fitted ensemble is exported to this JSON-able structure and evaluated here
without scikit-learn: every tree is a table of nodes (feature, threshold, children, leaf value),
all trees padded to one node count. Rows are evaluated QuickScorer-style (Lucchese et al.,
SIGIR 2015): every split of every tree is tested on every row at once, each split a row goes
right at rules out the leaves of its left subtree (a bit mask per split), and the exit leaf of a
tree is the leftmost leaf left — a fixed handful of array calls per ensemble whatever its depth,
where walking all trees level by level took several per level (on the ~1–30 rows a scene asks
about, the calls, not the arithmetic, are the cost). The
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
        if len(x) == 0 or self.n_trees == 0:
            return self.raw_from_leaves(np.zeros((len(x), self.n_trees)))
        return self.raw_from_leaves(self._leaf_values(x))

    def raw_from_leaves(self, values: FloatArray) -> FloatArray:
        """(N, n_outputs) raw scores from the (N, T) leaf values the rows reached in each tree:
        the baseline plus their sum per output."""
        n = len(values)
        out = np.tile(np.asarray(self.baseline, dtype=np.float64), (n, 1))
        if n and self.n_trees:
            out += values.reshape(n, -1, self.n_outputs).sum(axis=1)
        return out

    def _leaf_values(self, x: FloatArray) -> FloatArray:
        return _leaf_values(self._bits, x)

    def leaves(self, x: FloatArray) -> np.ndarray:
        """(N, T) the node (of its tree) where each row ends in each tree."""
        x = np.asarray(x, dtype=np.float64)
        if len(x) == 0 or self.n_trees == 0:
            return np.zeros((len(x), self.n_trees), np.int64)
        b = self._bits
        out: np.ndarray = b.leaf_node.take(b.leaf_offset + _exit_ordinals(b, x))
        return out

    @cached_property
    def _bits(self) -> _LeafBits:
        return _leaf_bits(self)

    def predict_proba(self, x: FloatArray) -> FloatArray:
        """(N, n_classes) class probabilities (binary: columns for classes 0 and 1)."""
        return self.proba_from_raw(self.raw(x))

    def proba_from_raw(self, r: FloatArray) -> FloatArray:
        """``predict_proba`` from this classifier's raw scores (``raw``)."""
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
        return self.predict_from_raw(self.raw(x))

    def predict_from_raw(self, r: FloatArray) -> FloatArray:
        """``predict`` from this ensemble's raw scores (``raw``)."""
        if self.kind == "regression":
            values: FloatArray = r[:, 0]
            return values
        labels = np.asarray(self.classes if self.classes else range(2), dtype=np.float64)
        picked: FloatArray = labels[self.proba_from_raw(r).argmax(axis=1)]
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
    def from_dict(cls, d: dict[str, Any], n_features: int | None = None) -> TreeEnsemble:
        """The ensemble of ``to_dict``; ValueError for one this evaluation cannot score (checked
        when loaded, not at its first answer: ``_check_ensemble``, ``_check_trees``)."""
        trees = d["trees"]
        _check_ensemble(d)
        e = _padded(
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
        _check_trees(e, n_features)
        return e


@dataclass(frozen=True)
class TreeStack:
    """Ensembles that read the same feature rows, evaluated as one: their trees side by side,
    so one set of array calls scores them all (``raw`` gives each ensemble's ``raw``, bit for
    bit: the same leaves, summed the same way)."""

    parts: tuple[TreeEnsemble, ...]

    def raw(self, x: FloatArray) -> list[FloatArray]:
        """Each part's (N, n_outputs) raw scores of the rows of ``x`` (N, F)."""
        x = np.asarray(x, dtype=np.float64)
        if len(x) == 0 or not any(e.n_trees for e in self.parts):
            return [e.raw(x) for e in self.parts]
        joined, bounds = self._joined
        values = _leaf_values(joined, x)
        return [
            e.raw_from_leaves(np.ascontiguousarray(values[:, a:b]))
            for e, a, b in zip(self.parts, bounds, bounds[1:], strict=False)
        ]

    @cached_property
    def _joined(self) -> tuple[_LeafBits, list[int]]:
        """The parts' splits as one ``_LeafBits`` (some part has trees: ``raw`` checks)."""
        bits = [e._bits for e in self.parts if e.n_trees]
        bounds = np.cumsum([0, *(e.n_trees for e in self.parts)]).tolist()
        width = max(len(b.leaf_node) // len(b.leaf_offset) for b in bits)
        dtype = max((b.drop.dtype for b in bits), key=lambda d: d.itemsize)

        def leaf_table(b: _LeafBits, table: np.ndarray) -> np.ndarray:
            t = table.reshape(len(b.leaf_offset), -1)
            return np.pad(t, ((0, 0), (0, width - t.shape[1]))).ravel()

        blocks, start = [], 0
        for b in bits:
            blocks += [(start + offset, s, t) for offset, s, t in b.blocks]
            start += len(b.feature)
        joined = _LeafBits(
            feature=np.concatenate([b.feature for b in bits]),
            threshold=np.concatenate([b.threshold for b in bits]),
            missing_right=np.concatenate([b.missing_right for b in bits]),
            drop=np.concatenate([b.drop.astype(dtype) for b in bits]),
            blocks=tuple(blocks),
            leaf_offset=np.arange(bounds[-1]) * width,
            leaf_node=np.concatenate([leaf_table(b, b.leaf_node) for b in bits]),
            leaf_value=np.concatenate([leaf_table(b, b.leaf_value) for b in bits]),
        )
        return joined, bounds


#: leaves a tree may have: they are the bits of one unsigned integer (``_LeafBits.drop``)
MAX_LEAVES = 64
_KINDS = ("binary", "multiclass", "regression")
_TREE_KEYS = ("feature", "threshold", "missing_left", "left", "right", "leaf", "value")


def _check_ensemble(d: dict[str, Any]) -> None:
    """What ``from_dict`` needs of a (hand-edited) model dict before building: a known kind,
    one baseline per output, trees with one entry per node in each array."""
    kind, n_out, base = d["kind"], int(d["n_outputs"]), list(d["baseline"])
    if kind not in _KINDS:
        raise ValueError(f"kind {kind!r} is not one of {', '.join(_KINDS)}")
    if n_out < 1 or len(base) != n_out or (kind != "multiclass" and n_out != 1):
        raise ValueError(f"{len(base)} baseline(s) for {n_out} output(s) of a {kind} ensemble")
    for k, t in enumerate(d["trees"]):
        m = len(t["leaf"])
        if m == 0 or any(len(t[key]) != m for key in _TREE_KEYS):
            raise ValueError(f"tree {k}: its node arrays differ in length (or it has no node)")


def _check_trees(e: TreeEnsemble, n_features: int | None) -> None:
    """The built trees' structure, all at once: splits of features ``0 ≤ f < n_features``
    whose children come after them (as scikit-learn numbers nodes: no cycle, every walk ends at
    a leaf), at most ``MAX_LEAVES`` leaves a tree, finite leaf values."""
    if not e.n_trees:
        return
    node = np.arange(e.feature.shape[1])
    real = node < e.size[:, None]
    split = real & ~e.is_leaf
    after = (e.left > node) & (e.left < e.size[:, None]) & (e.right > node) & (
        e.right < e.size[:, None]
    )
    bad = split & ~after
    if bad.any():
        k, j = (int(v) for v in np.argwhere(bad)[0])
        children = f"{e.left[k, j]}, {e.right[k, j]}"
        raise ValueError(f"tree {k} node {j}: children {children} not after it")
    top = np.inf if n_features is None else n_features
    bad = split & ((e.feature < 0) | (e.feature >= top))
    if bad.any():
        k, j = (int(v) for v in np.argwhere(bad)[0])
        raise ValueError(f"tree {k} node {j}: feature {e.feature[k, j]} of {n_features}")
    if not np.isfinite(e.value[real & e.is_leaf]).all():
        raise ValueError("a leaf value is not finite")
    n_leaves = int((real & e.is_leaf).sum(axis=1).max())
    if n_leaves > MAX_LEAVES:
        raise ValueError(f"a tree has {n_leaves} leaves; at most {MAX_LEAVES} are supported")


#: rows scored per block: the (rows, split slots) arrays of a 300-tree ensemble on 20,000 rows
#: took ~580 MB at once (training scores every row of a bench); each row is scored alone anyway
ROW_BLOCK = 2048


@dataclass(frozen=True, slots=True, kw_only=True)
class _LeafBits:
    """The splits of T trees in blocks of trees, a block of T_b trees with S_b slots each,
    slot-major (index offset + s · T_b + t; a tree with fewer than S_b splits is padded with
    splits that rule out nothing): one block per ensemble, one per part of a ``TreeStack``; and
    each tree's leaves left to right (index t · L + rank)."""

    feature: np.ndarray  # (K,) int
    threshold: np.ndarray  # (K,) float
    missing_right: np.ndarray  # (K,) bool: NaN goes right
    drop: np.ndarray  # (K,) unsigned: bits of the leaves ruled out if the row goes right
    blocks: tuple[tuple[int, int, int], ...]  # (offset, S_b, T_b), trees in order
    leaf_offset: np.ndarray  # (T,) int: t · L
    leaf_node: np.ndarray  # (T · L,) int: the node of the tree's leaf of each rank
    leaf_value: np.ndarray  # (T · L,) float: its value


def _leaf_values(b: _LeafBits, x: FloatArray) -> FloatArray:
    """(N, T) the value of the leaf each row of ``x`` reaches in each tree."""
    out: FloatArray = b.leaf_value.take(b.leaf_offset + _exit_ordinals(b, x))
    return out


def _exit_ordinals(b: _LeafBits, x: FloatArray) -> np.ndarray:
    """(N, T) the rank, left to right, of each row's exit leaf in each tree (QuickScorer: every
    split a row goes right at rules out the leaves of its left subtree; the exit leaf is the
    leftmost one left)."""
    if len(x) > ROW_BLOCK:
        return np.concatenate(
            [_exit_ordinals(b, x[i : i + ROW_BLOCK]) for i in range(0, len(x), ROW_BLOCK)]
        )
    xv = x.take(b.feature, axis=1)  # (N, K): every split slot of every tree
    go_right = xv > b.threshold  # NaN: False, then as trained
    if np.isnan(x).any():
        go_right |= np.isnan(xv) & b.missing_right
    ruled_out = go_right * b.drop
    n = len(x)
    alive = [  # never 0: the exit leaf is left
        ~np.bitwise_or.reduce(ruled_out[:, o : o + s * t].reshape(n, s, t), axis=1)
        for o, s, t in b.blocks
    ]
    alive_all = alive[0] if len(alive) == 1 else np.concatenate(alive, axis=1)
    lowest = alive_all & (~alive_all + b.drop.dtype.type(1))
    ordinal: np.ndarray = np.frexp(lowest.astype(np.float64))[1] - 1  # exact: a power of 2
    return ordinal


def _tree_leaves(
    is_leaf: list[bool], left: list[int], right: list[int]
) -> tuple[list[int], list[int], list[int]]:
    """A tree's leaves left to right, its splits, and per split the bits (leaf ranks) of the
    leaves of its left subtree."""
    order: list[int] = []
    below: dict[int, int] = {}
    splits: list[int] = []
    stack = [(0, False)]
    while stack:  # depth first, left before right; a split is done when both children are
        k, done = stack.pop()
        if is_leaf[k]:
            below[k] = 1 << len(order)
            order.append(k)
        elif done:
            below[k] = below[left[k]] | below[right[k]]
        else:
            splits.append(k)
            stack += [(k, True), (right[k], False), (left[k], False)]
    return order, splits, [below[left[k]] for k in splits]


def _leaf_bits(e: TreeEnsemble) -> _LeafBits:
    trees = [
        _tree_leaves(*rows)
        for rows in zip(e.is_leaf.tolist(), e.left.tolist(), e.right.tolist(), strict=True)
    ]
    n_leaves = max(len(order) for order, _, _ in trees)
    if n_leaves > MAX_LEAVES:
        raise ValueError(f"a tree has {n_leaves} leaves; at most {MAX_LEAVES} are supported")
    n_splits = max(len(splits) for _, splits, _ in trees)
    # (T, S) split nodes and their masks, padded with node 0 and a mask that rules out nothing
    node = np.array([s + [0] * (n_splits - len(s)) for _, s, _ in trees], np.int64)
    drop = np.array([d + [0] * (n_splits - len(d)) for _, _, d in trees], np.uint64)
    real = np.arange(n_splits) < np.array([len(splits) for _, splits, _ in trees])[:, None]
    leaf_node = np.array([o + [0] * (n_leaves - len(o)) for o, _, _ in trees], np.int64)
    bits = next(d for d in (np.uint16, np.uint32, np.uint64) if np.iinfo(d).bits >= n_leaves)
    at = (np.arange(e.n_trees)[:, None], node.reshape(e.n_trees, n_splits))
    return _LeafBits(
        feature=np.where(real, e.feature[at], 0).T.ravel(),
        threshold=np.where(real, e.threshold[at], 0.0).T.ravel(),
        missing_right=(real & ~e.missing_left[at]).T.ravel(),
        drop=drop.reshape(e.n_trees, n_splits).astype(bits).T.ravel(),
        blocks=((0, n_splits, e.n_trees),),
        leaf_offset=np.arange(e.n_trees) * n_leaves,
        leaf_node=leaf_node.ravel(),
        leaf_value=np.take_along_axis(e.value, leaf_node.reshape(e.n_trees, -1), axis=1).ravel(),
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
