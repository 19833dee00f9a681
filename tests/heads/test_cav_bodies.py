"""Other CAVs' bodies as rows of the asker's object table (``heads.objects.with_cav_bodies``)."""

from __future__ import annotations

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


def test_a_detected_body_is_placed_where_the_cav_is() -> None:
    """A detection within 2 m of another CAV is its body: no extra row, and the row takes the
    CAV's shared position (a detection 0.2-0.6 m off misses the official 0.5 m threshold)."""
    plan = [(5 * k, 0) for k in range(1, 7)]
    base = make_table([(20.3, 0.8, 0.0, 0.0), (40.0, 3.0, 0.0, 0.0)], plan=plan,
                      others=[cav("cav1", (20.0, 1.0))])
    t = with_cav_bodies(base)
    assert len(t) == 2 and t.body_of == ()
    assert t.xy.tolist() == [[20.0, 1.0], [40.0, 3.0]]
    assert base.xy[0].tolist() == [20.3, 0.8]  # the input table is not changed


def test_the_askers_own_body_keeps_the_detections_position() -> None:
    """The other CAV's detection of the asker is an object of the official labels at the
    annotator's box, not at the asker's pose (the box's offset decides the official "behind"
    test), so it is not moved; the asker never gets a body row of its own."""
    plan = [(5 * k, 0) for k in range(1, 7)]
    base = make_table([(0.4, -0.3, 0.0, 0.0)], plan=plan)
    assert with_cav_bodies(base).xy.tolist() == [[0.4, -0.3]]
    assert len(with_cav_bodies(make_table([(9.0, 0.0, 0.0, 0.0)], plan=plan))) == 1


def test_only_the_nearest_row_is_the_other_cavs_body() -> None:
    plan = [(5 * k, 0) for k in range(1, 7)]
    base = make_table([(21.5, 0.9, 0.0, 0.0), (20.4, 1.3, 0.0, 0.0)], plan=plan,
                      others=[cav("cav1", (20.0, 1.0))])
    assert with_cav_bodies(base).xy.tolist() == [[21.5, 0.9], [20.0, 1.0]]


def test_nq5_does_not_name_the_askers_own_body() -> None:
    """NQ5 lists its context's objects less the asker's own body (a wrong one costs the official
    one-to-one L2 tens of metres, a right one gains nothing the asker does not know)."""
    from gmark_rdf.heads.motion import answer_nq5

    plan = [(5 * k, 0) for k in range(1, 7)]
    t = with_cav_bodies(make_table([(0.3, 0.2, 0.0, 0.0), (12.0, 3.0, 0.0, 0.0)], plan=plan))
    q = ("I am CAV_EGO at (0.0,0.0). Where might those notable objects move? Context: Is there "
         "anything? There is a car at (0.0,0.0). There is a car at (12.0,3.0). ")
    answer = answer_nq5(t, q)
    assert "(12.0,3.0)" in answer and "(0.0,0.0)" not in answer
