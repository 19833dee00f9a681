"""Hand-made object tables for the Q5–Q9 head tests."""

from __future__ import annotations

import numpy as np

from gmark_rdf.heads.objects import CavState, ObjectTable


def cav(agent_id, xy, plan=(), yaw=0.0):
    return CavState(
        agent_id=agent_id,
        xy=np.asarray(xy, float),
        yaw_rad=yaw,
        plan_xy=np.asarray(plan, float).reshape(-1, 2),
        plan_dt_s=0.5,
        sensor_range_m=50.0,
    )


def make_table(rows, *, plan, others=(), history=None, t_s=0.0):
    """rows: (x, y, vx, vy), velocity NaN allowed; the asker is "ego" at the origin."""
    r = np.asarray(rows, float).reshape(-1, 4)
    n = len(r)
    return ObjectTable(
        asker=cav("ego", (0, 0), plan),
        others=tuple(others),
        xy=r[:, :2],
        velocity_mps=r[:, 2:],
        size_m=np.tile([4.6, 1.9], (n, 1)),
        yaw_rad=np.zeros(n),
        confidence=np.full(n, 0.9),
        visible=np.ones(n, bool),
        history=tuple(history or [np.empty((0, 3))] * n),
        t_s=t_s,
    )
