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
