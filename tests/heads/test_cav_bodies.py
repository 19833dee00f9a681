"""Other CAVs' bodies as rows of the asker's object table (``heads.objects.with_cav_bodies``)."""

from __future__ import annotations

import numpy as np

from gmark_rdf.heads.objects import with_cav_bodies
from tests.heads.tables import cav, make_table


def test_a_body_nobody_detected_is_a_row_visible_to_the_asker() -> None:
    """In the labels another CAV's body is an object only when the asker annotated it, so the
    asker's detector missing it must not make it an object invisible to the asker (a false Q3
    answer for CAV_1 on most real dev frames)."""
    plan = [(5 * k, 0) for k in range(1, 7)]
    t = with_cav_bodies(make_table([(10.0, 0.0, 0.0, 0.0)], plan=plan,
                                   others=[cav("cav1", (20.0, 1.0), plan)]))
    assert len(t) == 2 and t.body_of == ("", "cav1")
    assert t.xy[1].tolist() == [20.0, 1.0] and bool(t.visible[1]) and t.confidence[1] == 1.0


def test_no_body_row_where_a_row_already_lies() -> None:
    plan = [(5 * k, 0) for k in range(1, 7)]
    base = make_table([(20.3, 0.8, 0.0, 0.0)], plan=plan, others=[cav("cav1", (20.0, 1.0))])
    t = with_cav_bodies(base)
    assert len(t) == 1 and np.array_equal(t.xy, base.xy)
