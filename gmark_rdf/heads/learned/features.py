"""Feature rows of the learned heads: ψ(h) of the KG (``gmark_rdf.kg.features``) for KG methods,
the same named columns from an object table for methods without a KG (0 where the table has no
such evidence: constant over all of that method's data, so its own fitted trees never split on
it), plus what the question tells (the asker, its plan) and the rule's own reading of the row.

Every column is computed from the scene a method built and from the question text: never from
a record's reference fields (answer, distances, future strings, suggested classes) nor from
future frames (the scene's history is strictly older; ``tests/heads/test_learned_features.py``
holds both).
"""

from __future__ import annotations

import numpy as np

from gmark_rdf.heads.candidates import compute_future_samples
from gmark_rdf.heads.objects import ObjectTable
from gmark_rdf.kg.features import COLUMNS as PSI
from gmark_rdf.kg.features import compute_features
from gmark_rdf.kg.model import EnrichedKG
from gmark_rdf.kg.temporal import compute_chain_motion
from gmark_rdf.scene.model import FloatArray

_NO_PATH_M = 1e3
#: the ψ columns an object table supports (``compute_psi``'s table path); the rest are 0 there
TABLE_COLUMNS: tuple[str, ...] = (
    "x_m",
    "y_m",
    "range_from_ego_m",
    "length_m",
    "width_m",
    "cos_yaw",
    "sin_yaw",
    "vx_mps",
    "vy_mps",
    "speed_mps",
    "has_velocity",
    "history_len",
    "track_age_s",
    "track_vx_mps",
    "track_vy_mps",
    "track_speed_mps",
    "cos_heading",
    "sin_heading",
    "turn_rate_rad_s",
    "confidence",
    "asker_visible",
    "asker_distance_m",
    "asker_longitudinal_m",
    "asker_lateral_m",
    "path_distance_m",
)


_RECENT: list[tuple[ObjectTable, EnrichedKG | None, FloatArray]] = []
_RECENT_SIZE = 4


def compute_psi(table: ObjectTable, kg: EnrichedKG | None) -> FloatArray:
    """(N, len(PSI)) ψ of the table's rows: the KG's feature bank for the table's asker, else the
    columns an object table supports (the rest 0). The heads of one view ask for it several
    times (Q1–Q4, Q5, Q7, Q9): the last few results are kept, keyed by the objects' identity
    (tables and KGs are immutable); the returned array must not be modified."""
    for t, k, psi in _RECENT:
        if t is table and k is kg:
            return psi
    psi = _compute_psi(table, kg)
    psi.setflags(write=False)
    _RECENT.insert(0, (table, kg, psi))
    del _RECENT[_RECENT_SIZE:]
    return psi


def _compute_psi(table: ObjectTable, kg: EnrichedKG | None) -> FloatArray:
    if kg is not None:
        psi = compute_features(kg, table.asker.agent_id).values
        if len(table) == len(psi):
            return psi
        # other CAVs' body rows follow the hypotheses (``heads.objects.with_cav_bodies``): what
        # a table can tell of them, as for a method without a KG
        return np.vstack([psi, _table_psi(table, len(psi))])
    return _table_psi(table)


def _table_psi(table: ObjectTable, start: int = 0) -> FloatArray:
    """ψ of the table's rows from ``start`` on (each row's own: a row's values do not depend on
    the other rows)."""
    n = len(table) - start
    out = np.zeros((n, len(PSI)))
    if n <= 0:
        return out
    col = {c: i for i, c in enumerate(PSI)}
    xy, yaw = table.xy[start:], table.yaw_rad[start:]
    vel = table.velocity_mps[start:]
    has_vel = np.isfinite(vel[:, 0])
    v0 = np.where(has_vel[:, None], vel, 0.0)
    rel = xy - table.asker.xy
    c, s = np.cos(table.asker.yaw_rad), np.sin(table.asker.yaw_rad)
    path = _path_distance(table, xy)
    history = table.history[start:]
    values = {
        "x_m": xy[:, 0],
        "y_m": xy[:, 1],
        "range_from_ego_m": np.hypot(xy[:, 0], xy[:, 1]),
        "length_m": table.size_m[start:, 0],
        "width_m": table.size_m[start:, 1],
        "cos_yaw": np.cos(yaw),
        "sin_yaw": np.sin(yaw),
        "vx_mps": v0[:, 0],
        "vy_mps": v0[:, 1],
        "speed_mps": np.hypot(v0[:, 0], v0[:, 1]),
        "has_velocity": has_vel.astype(float),
        "history_len": np.array([len(h) for h in history], dtype=float),
        "confidence": table.confidence[start:],
        "asker_visible": table.visible[start:].astype(float),
        "asker_distance_m": np.hypot(rel[:, 0], rel[:, 1]),
        "asker_longitudinal_m": rel[:, 0] * c + rel[:, 1] * s,
        "asker_lateral_m": -rel[:, 0] * s + rel[:, 1] * c,
        "path_distance_m": np.where(np.isfinite(path), path, _NO_PATH_M),
    }
    for name, v in values.items():
        out[:, col[name]] = v
    for k, track in enumerate(history):  # a row's own tracker history, as a chain
        m = compute_chain_motion(track, (table.t_s, *xy[k])) if len(track) else None
        heading = yaw[k] if m is None or m.heading_rad is None else m.heading_rad
        v = np.zeros(2) if m is None else np.nan_to_num(m.velocity_mps)
        out[k, col["track_age_s"]] = 0.0 if m is None else m.age_s
        out[k, col["track_vx_mps"]], out[k, col["track_vy_mps"]] = v
        out[k, col["track_speed_mps"]] = float(np.hypot(*v))
        out[k, col["cos_heading"]], out[k, col["sin_heading"]] = np.cos(heading), np.sin(heading)
        out[k, col["turn_rate_rad_s"]] = 0.0 if m is None else m.turn_rate_rad_s
    return out


def _path_distance(table: ObjectTable, xy: FloatArray) -> FloatArray:
    """(N,) the closest distance of each point ``xy`` (N, 2) to the asker's planned positions at
    0.1 … 3.0 s."""
    if len(xy) == 0:
        return np.empty(0)
    te = compute_future_samples(table.asker)
    d = np.linalg.norm(xy[:, None, :] - te[None, :, :], axis=2)
    out: FloatArray = d.min(axis=1)
    return out
