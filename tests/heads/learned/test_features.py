"""The learned heads' feature rows: what an object table can give, and nothing else."""

from __future__ import annotations

import numpy as np

from gmark_rdf.heads.learned.features import TABLE_COLUMNS, compute_psi
from gmark_rdf.heads.objects import ObjectTable
from gmark_rdf.kg.features import COLUMNS as PSI
from tests.heads.tables import cav


def test_an_object_table_fills_exactly_its_table_columns() -> None:
    n = 3
    history = tuple(
        np.array([[9.6, 8.0 + k, 1.0 + 0.3 * k], [9.8, 9.0 + k, 1.2 + 0.3 * k]]) for k in range(n)
    )
    table = ObjectTable(
        asker=cav("ego", (0.0, 0.0), plan=[(5.0, 0.5), (10.0, 1.0)], yaw=0.1),
        others=(),
        xy=np.array([[10.0 + k, 1.5 + 0.3 * k] for k in range(n)]),
        velocity_mps=np.full((n, 2), 2.0),
        size_m=np.full((n, 2), 3.0),
        yaw_rad=np.full(n, 0.4),
        confidence=np.full(n, 0.7),
        visible=np.ones(n, dtype=bool),
        history=history,
        t_s=10.0,
    )
    psi = compute_psi(table, None)
    filled = {c for i, c in enumerate(PSI) if np.any(psi[:, i] != 0)}
    assert filled == set(TABLE_COLUMNS)
