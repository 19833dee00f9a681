"""Trees exported from scikit-learn predict exactly what scikit-learn predicts, from JSON too."""

from __future__ import annotations

import json

import numpy as np
import pytest
from sklearn.ensemble import HistGradientBoostingClassifier, HistGradientBoostingRegressor

from gmark_rdf.heads.learned.forest import (
    MAX_LEAVES,
    ROW_BLOCK,
    TreeEnsemble,
    TreeStack,
    _padded,
    constant_classifier,
    fit_classifier,
    from_sklearn,
)


def data(seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    x = rng.normal(size=(1500, 5))
    x[rng.random(x.shape) < 0.05] = np.nan  # missing values go where training sent them
    z = np.nan_to_num(x)
    return x, z[:, 0] + z[:, 1] ** 2 - 0.5 * z[:, 2]


def roundtrip(e: TreeEnsemble) -> TreeEnsemble:
    return TreeEnsemble.from_dict(json.loads(json.dumps(e.to_dict())))


@pytest.mark.parametrize("kind", ["binary", "multiclass", "regression"])
def test_export_equals_sklearn_after_a_json_round_trip(kind: str) -> None:
    x, t = data()
    if kind == "regression":
        est = HistGradientBoostingRegressor(max_iter=30, random_state=0).fit(x, t)
        want = est.predict(x)
    else:
        y = (t > 1).astype(int) if kind == "binary" else np.digitize(t, [-0.5, 1.0, 2.5])
        est = HistGradientBoostingClassifier(max_iter=30, random_state=0).fit(x, y)
        want = est.predict_proba(x)
    e = roundtrip(from_sklearn(est, x))
    assert e.kind == kind
    got = e.predict(x) if kind == "regression" else e.predict_proba(x)
    assert np.allclose(got, want, rtol=1e-12, atol=1e-12)
    if kind != "regression":
        assert (e.predict(x) == est.predict(x)).all()


def test_an_export_that_differs_from_sklearn_is_refused() -> None:
    """If scikit-learn's internals changed meaning, its own predictions and the exported trees
    would disagree: the export refuses instead of writing a wrong model."""
    x, t = data()
    est = HistGradientBoostingRegressor(max_iter=5, random_state=0).fit(x, t)
    original = est.predict
    est.predict = lambda rows: original(rows) + 1e-3  # type: ignore[method-assign]
    with pytest.raises(ValueError, match="do not reproduce"):
        from_sklearn(est, x)


def test_one_class_gives_a_constant_classifier() -> None:
    x, _ = data()
    e = roundtrip(fit_classifier(HistGradientBoostingClassifier(), x, np.full(len(x), 3)))
    assert (e.predict(x[:10]) == 3).all() and e.n_trees == 0
    assert constant_classifier(1).predict_proba(x[:2]).tolist() == [[1.0], [1.0]]


def test_empty_input_and_fixed_json() -> None:
    x, t = data()
    est = HistGradientBoostingRegressor(max_iter=3, random_state=0).fit(x, t)
    e = from_sklearn(est, x)
    assert e.raw(np.empty((0, 5))).shape == (0, 1)
    # same model, same bytes
    a = json.dumps(e.to_dict(), sort_keys=True)
    b = json.dumps(roundtrip(e).to_dict(), sort_keys=True)
    assert a == b


def _walk_leaves(e: TreeEnsemble, row: np.ndarray) -> list[int]:
    """The leaf of one row in each tree, node by node (the rule the arrays implement)."""
    leaves = []
    for t in range(e.n_trees):
        k = 0
        while not e.is_leaf[t, k]:
            v = row[e.feature[t, k]]
            left = bool(e.missing_left[t, k]) if np.isnan(v) else v <= e.threshold[t, k]
            k = int(e.left[t, k] if left else e.right[t, k])
        leaves.append(k)
    return leaves


def _walk(e: TreeEnsemble, row: np.ndarray) -> np.ndarray:
    """Raw scores of one row, tree by tree and node by node."""
    out = np.asarray(e.baseline, dtype=np.float64).copy()
    values = e.value[np.arange(e.n_trees), _walk_leaves(e, row)]
    out += values.reshape(-1, e.n_outputs).sum(axis=0)
    return out


@pytest.mark.parametrize("kind", ["binary", "multiclass"])
def test_the_array_traversal_reaches_the_leaves_a_node_walk_reaches(kind: str) -> None:
    """All rows and trees traversed together give every row the leaves a walk down each tree
    gives it: values exactly at a threshold go left, NaN where training sent missing values,
    a row alone or among others alike."""
    x, t = data(1)
    y = (t > 1).astype(int) if kind == "binary" else np.digitize(t, [-0.5, 1.0, 2.5])
    e = from_sklearn(HistGradientBoostingClassifier(max_iter=20, random_state=0).fit(x, y), x)
    thresholds = e.threshold[~e.is_leaf]
    rng = np.random.default_rng(2)
    rows = rng.choice(thresholds, size=(60, x.shape[1]))  # on a threshold: goes left
    rows[rng.random(rows.shape) < 0.15] = np.nan
    rows[:20] = np.nextafter(rows[:20], np.inf)  # just above: goes right
    batch = e.raw(rows)
    leaves = e.leaves(rows)
    for k, row in enumerate(rows):
        assert leaves[k].tolist() == _walk_leaves(e, row)
        want = _walk(e, row)
        np.testing.assert_allclose(batch[k], want, rtol=1e-12, atol=1e-12)
        np.testing.assert_array_equal(e.raw(row[None])[0], batch[k])


def _tree(shape: str) -> tuple[np.ndarray, ...]:
    """A hand-made tree: "leaf" (a single leaf), or "chain" (splits on features 0, 1, 2, each
    sending values above 0.5 right into the next split: 4 leaves, the deepest two right)."""
    if shape == "leaf":
        return tuple(np.asarray(v) for v in ([0], [0.0], [False], [0], [0], [True], [7.0]))
    feature = [0, 0, 1, 0, 2, 0, 0]
    threshold = [0.5, 0, 0.5, 0, 0.5, 0, 0]
    missing_left = [True, False, False, False, True, False, False]
    left = [1, 0, 3, 0, 5, 0, 0]
    right = [2, 0, 4, 0, 6, 0, 0]
    leaf = [False, True, False, True, False, True, True]
    value = [0, 1.0, 0, 2.0, 0, 3.0, 4.0]
    columns = (feature, threshold, missing_left, left, right, leaf, value)
    return tuple(np.asarray(v) for v in columns)


def test_trees_of_one_leaf_and_of_uneven_depth_are_evaluated_together() -> None:
    """Trees padded to one split count: a single leaf, and a chain whose leaves sit at depths
    1 to 3; NaN follows each split's missing-value side."""
    e = _padded(
        kind="regression", n_outputs=1, baseline=(0.5,), classes=(), depth=3,
        trees=[_tree("leaf"), _tree("chain"), _tree("leaf")],
    )
    nan = np.nan
    rows = np.array([[0.0, 0, 0], [1, 0, 0], [1, 1, 0], [1, 1, 1], [nan, 1, 1], [1, nan, nan]])
    assert e.leaves(rows)[:, 1].tolist() == [1, 3, 5, 6, 1, 5]
    assert e.leaves(rows)[:, [0, 2]].tolist() == [[0, 0]] * len(rows)
    assert e.raw(rows)[:, 0].tolist() == [15.5, 16.5, 17.5, 18.5, 15.5, 17.5]
    for row in rows:
        assert e.leaves(row[None])[0].tolist() == _walk_leaves(e, row)
    stumps = _padded(
        kind="regression", n_outputs=1, baseline=(0.5,), classes=(), depth=0,
        trees=[_tree("leaf"), _tree("leaf")],
    )
    assert stumps.raw(rows)[:, 0].tolist() == [14.5] * len(rows)


def test_a_tree_with_more_leaves_than_the_bit_masks_hold_is_refused() -> None:
    """Leaves are bits of one integer: a tree of more than MAX_LEAVES leaves says so."""
    n = MAX_LEAVES + 1  # a chain of n - 1 splits, each one's left child a leaf
    feature = np.zeros(2 * n - 1, np.int64)
    is_leaf = np.ones(2 * n - 1, bool)
    left = np.zeros(2 * n - 1, np.int64)
    right = np.zeros(2 * n - 1, np.int64)
    for k in range(n - 1):
        is_leaf[2 * k] = False
        left[2 * k], right[2 * k] = 2 * k + 1, 2 * k + 2
    tree = (feature, np.zeros(2 * n - 1), np.zeros(2 * n - 1, bool), left, right, is_leaf,
            np.ones(2 * n - 1))
    e = _padded(kind="regression", n_outputs=1, baseline=(0.0,), classes=(), depth=n - 1,
                trees=[tree])
    with pytest.raises(ValueError, match=f"{n} leaves; at most {MAX_LEAVES}"):
        e.raw(np.zeros((1, 1)))


def test_a_stack_scores_each_ensemble_exactly_as_it_does_alone() -> None:
    """Ensembles of different kinds, depths and tree counts evaluated side by side (one of them
    without trees) give each its own raw scores, bit for bit."""
    x, t = data(3)
    parts = (
        from_sklearn(HistGradientBoostingRegressor(max_iter=12, random_state=0).fit(x, t), x),
        from_sklearn(
            HistGradientBoostingClassifier(max_iter=7, max_leaf_nodes=5, random_state=0).fit(
                x, np.digitize(t, [-0.5, 1.0, 2.5])
            ),
            x,
        ),
        constant_classifier(2),
        from_sklearn(HistGradientBoostingClassifier(max_iter=9, random_state=0).fit(x, t > 1), x),
    )
    stack = TreeStack(parts)
    for rows in (x[:1], x[:37], x[:0]):
        for got, e in zip(stack.raw(rows), parts, strict=True):
            assert got.tobytes() == e.raw(rows).tobytes()


def test_a_stack_without_trees_gives_each_part_its_baseline() -> None:
    def bare(b: float) -> TreeEnsemble:
        return _padded(kind="regression", n_outputs=1, baseline=(b,), classes=(), depth=0,
                       trees=[])

    raw = TreeStack((bare(0.5), bare(-2.0))).raw(np.zeros((3, 2)))
    assert [r.tolist() for r in raw] == [[[0.5]] * 3, [[-2.0]] * 3]
    assert TreeStack(()).raw(np.zeros((3, 2))) == []


def test_rows_past_a_block_score_as_they_do_alone() -> None:
    """Rows are scored ROW_BLOCK at a time (memory): every row's score is its own, bit for bit."""
    x, t = data()
    est = HistGradientBoostingRegressor(max_iter=20, random_state=0).fit(x, t)
    e = from_sklearn(est, x[:50])
    rows = np.concatenate([x] * (2 * ROW_BLOCK // len(x) + 1))  # > 2 blocks, a partial last
    assert len(rows) > 2 * ROW_BLOCK and len(rows) % ROW_BLOCK
    whole = e.raw(rows)
    alone = np.concatenate([e.raw(rows[i : i + 1]) for i in range(0, len(rows), 97)])
    assert np.array_equal(whole[::97], alone)
    assert np.array_equal(e.leaves(rows)[: len(x)], e.leaves(x))
