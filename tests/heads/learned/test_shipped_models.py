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
