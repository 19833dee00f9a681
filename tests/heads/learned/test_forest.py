"""Trees exported from scikit-learn predict exactly what scikit-learn predicts, from JSON too."""

from __future__ import annotations

import json

import numpy as np
import pytest
from sklearn.ensemble import HistGradientBoostingClassifier, HistGradientBoostingRegressor

from gmark_rdf.heads.learned.forest import (
    TreeEnsemble,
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


def _walk(e: TreeEnsemble, row: np.ndarray) -> np.ndarray:
    """Raw scores of one row, tree by tree and node by node (the rule the arrays implement)."""
    out = np.asarray(e.baseline, dtype=np.float64).copy()
    leaves = np.empty((e.n_trees,))
    for t in range(e.n_trees):
        k = 0
        while not e.is_leaf[t, k]:
            v = row[e.feature[t, k]]
            left = bool(e.missing_left[t, k]) if np.isnan(v) else v <= e.threshold[t, k]
            k = int(e.left[t, k] if left else e.right[t, k])
        leaves[t] = e.value[t, k]
    out += leaves.reshape(-1, e.n_outputs).sum(axis=0)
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
    for k, row in enumerate(rows):
        want = _walk(e, row)
        np.testing.assert_allclose(batch[k], want, rtol=1e-12, atol=1e-12)
        np.testing.assert_array_equal(e.raw(row[None])[0], batch[k])
