from gmark_rdf.sim import synth_scene


def test_synth_scene_is_valid_plausible_and_seeded(assert_valid_scene):
    a = synth_scene(seed=2, history=2)
    assert_valid_scene(a)
    assert a == synth_scene(seed=2, history=2)
    assert a != synth_scene(seed=3, history=2)
    assert len(a["history"]) == 2 and len(a["agents"]) == 2
    classes = {o["class"] for ag in a["agents"] for o in ag["observations"]}
    assert len(classes) >= 2
    ego_tracks = {o["track_id"].split("-t")[-1] for o in a["agents"][0]["observations"]}
    partner = [
        o for o in a["agents"][1]["observations"] if o["track_id"].split("-t")[-1] not in ego_tracks
    ]
    assert partner  # objects only the partner reports


def test_synth_scene_more_agents_and_oracle(assert_valid_scene):
    s = synth_scene(agents=3, seed=1, profile="oracle")
    assert_valid_scene(s)
    assert [a["agent_id"] for a in s["agents"]] == ["ego", "cav1", "cav2"]
    assert all(o["confidence"] == 1.0 for a in s["agents"] for o in a["observations"])
