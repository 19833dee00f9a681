"""Views of one parsed scene share its asker-independent work and equal the views built alone."""

from __future__ import annotations

import pytest

from gmark_rdf.bench.baselines import build_method_view
from gmark_rdf.kg.pipeline import track_hypotheses_once
from gmark_rdf.scene import parse_scene
from tests.conftest import moving_scene
from tests.kg.test_pipeline import assert_same_kg


def _delayed(seed: int) -> dict:
    """A moving scene whose partners' messages are 0.1 s old in every frame (latency
    compensation moves them) and report velocities (it moves their detections too)."""
    raw = moving_scene(seed)
    for frame in [raw, *raw["history"]]:
        for a in frame["agents"]:
            if a["role"] != "ego":
                a["timestamp_s"] = frame["timestamp_s"] - 0.1
                for o in a["observations"]:
                    o["velocity_mps"] = [5.0, 0.5]
    return raw


@pytest.mark.parametrize("seed", [1, 2, 4, 5])
@pytest.mark.parametrize("method", ["gmark", "ego-only"])
def test_views_from_one_parsed_scene_equal_views_built_alone(seed, method):
    raw = _delayed(seed)
    parsed = parse_scene(raw)
    for asker in [a["agent_id"] for a in raw["agents"]]:
        for xy, plan in [(None, None), ((0.5, -0.2), [[4.0, 0.1], [8.0, 0.3]])]:
            shared = build_method_view(raw, method, asker_id=asker, asker_xy=xy,
                                       asker_plan=plan, parsed=parsed)
            alone = build_method_view(raw, method, asker_id=asker, asker_xy=xy, asker_plan=plan)
            assert shared.kg is not None and alone.kg is not None
            assert_same_kg(shared.kg, alone.kg)


def test_the_views_of_a_parsed_scene_share_one_tracking_per_evidence():
    raw = _delayed(2)
    parsed = parse_scene(raw)
    views = [build_method_view(raw, "gmark", asker_id=a, asker_xy=xy, parsed=parsed)
             for a in ("ego", "cav1") for xy in (None, (1.0, 0.5))]
    assert all(v.kg is not None and v.kg.temporal is track_hypotheses_once(parsed).links
               for v in views)
    ego_only = [build_method_view(raw, "ego-only", asker_id=a, parsed=parsed).kg
                for a in ("ego", "cav1")]
    assert ego_only[0] is not None and ego_only[1] is not None
    assert ego_only[0].temporal is not ego_only[1].temporal  # each asker's own evidence
    assert len(ego_only[0].hypotheses) < len(views[0].kg.hypotheses)  # type: ignore[union-attr]


def test_late_fusion_fuses_by_confidence_and_gmark_by_precision():
    """A car 10 m from the ego and 49 m from the partner: late fusion's list (boxes and scores,
    no provenance) puts it at the confidence-weighted mean, the KG leans to the ego's box."""
    from tests.conftest import agent, obs, scene

    raw = scene([agent("ego", "ego", observations=[obs("e", 10.0, 0.0, 0.6)]),
                 agent("p", x=60.0, observations=[obs("p", 11.0, 1.0, 0.9)])])
    lf = build_method_view(raw, "late-fusion", asker_id="ego").table
    kg = build_method_view(raw, "gmark", asker_id="ego").table
    assert lf.xy[0] == pytest.approx([(0.6 * 10 + 0.9 * 11) / 1.5, 0.9 / 1.5])
    assert kg.xy[0][0] < 10.3 < lf.xy[0][0]
