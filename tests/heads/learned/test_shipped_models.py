"""The model files shipped in the package fit this code: editing what they were trained on
(``model_file.HASHED_MODULES``, the queries) without ``gmark train --out
gmark_rdf/heads/learned/models`` fails here, not at a user's first ``bench run``."""

from __future__ import annotations

import pytest

from gmark_rdf.bench.baselines import METHODS
from gmark_rdf.heads.answers import heads_config
from gmark_rdf.heads.learned.model_file import default_model_path, load_models
from gmark_rdf.heads.retrieval import SEMANTICS


@pytest.mark.parametrize("semantics", SEMANTICS)
@pytest.mark.parametrize("method", METHODS)
def test_every_method_and_semantics_has_a_usable_shipped_model(method: str, semantics: str
                                                               ) -> None:
    path = default_model_path(method, semantics)
    assert path.is_file(), f"{path} is not shipped: gmark train --out {path.parent}"
    models = load_models(path)  # a ConfigError names the file and the command
    assert (models.method, models.semantics) == (method, semantics)
    assert models.training.get("recipe"), "shipped files come from the recipe (gmark train)"


@pytest.mark.parametrize("semantics", SEMANTICS)
def test_the_service_and_cli_answer_with_the_shipped_models_by_default(semantics: str) -> None:
    cfg = heads_config(semantics)
    assert cfg.heads == "learned" and cfg.models is not None


def test_a_model_file_that_does_not_fit_is_a_config_error_at_load(tmp_path) -> None:
    """Edited by hand (its code hash still this code's): a missing head field, a tree of more
    leaves than the evaluation holds — named at load, not a traceback at the first answer."""
    import json

    from gmark_rdf.errors import ConfigError
    from gmark_rdf.heads.learned.forest import MAX_LEAVES

    d = json.loads(default_model_path("gmark", "official").read_text(encoding="utf-8"))
    broken = json.loads(json.dumps(d))
    del broken["heads"]["control"]["speed_threshold"]
    path = tmp_path / "m.json"
    path.write_text(json.dumps(broken), encoding="utf-8")
    with pytest.raises(ConfigError, match=r"not a valid gmark model file.*speed_threshold"):
        load_models(path)
    wide = json.loads(json.dumps(d))
    tree = wide["heads"]["retrieval"]["accept"]["trees"][0]
    n = MAX_LEAVES + 1
    tree.update(feature=[0] * n, threshold=[0] * n, missing_left=[0] * n, left=[0] * n,
                right=[0] * n, leaf=[1] * n, value=[0] * n)
    path.write_text(json.dumps(wide), encoding="utf-8")
    with pytest.raises(ConfigError, match=f"{n} leaves; at most {MAX_LEAVES}"):
        load_models(path)
    # a cycle (was an endless walk growing its stack until the machine ran out of memory), a
    # feature past the head's columns, an unknown kind, heads not an object, deep nesting
    def split_of(e: dict) -> tuple[dict, int]:
        t = e["trees"][0]
        return t, next(j for j, lf in enumerate(t["leaf"]) if not lf)

    edits = {
        "not after it": lambda e: split_of(e)[0]["left"].__setitem__(split_of(e)[1], 0),
        "feature 9999": lambda e: split_of(e)[0]["feature"].__setitem__(split_of(e)[1], 9999),
        "kind 'foo'": lambda e: e.update(kind="foo"),
    }
    for says, edit in edits.items():
        bad = json.loads(json.dumps(d))
        edit(bad["heads"]["retrieval"]["accept"])
        path.write_text(json.dumps(bad), encoding="utf-8")
        with pytest.raises(ConfigError, match=says):
            load_models(path)
    for text in (json.dumps(dict(d, heads=[])), "[" * 100_000 + "]" * 100_000):
        path.write_text(text, encoding="utf-8")
        with pytest.raises(ConfigError, match=r"not a (valid )?gmark model file"):
            load_models(path)
    d["code_hash"] = "0" * 64
    path.write_text(json.dumps(d), encoding="utf-8")
    with pytest.raises(ConfigError, match="gmark train"):
        load_models(path)
