"""Kit reading: single file, folder, malformed frames."""

from __future__ import annotations

import copy
import gzip
import json
from pathlib import Path

import pytest
from bench_kits import scenario_kit, write_kit

from gmark_rdf.bench.kit import load_kit_frames, parse_kit_frame, parse_kit_frames
from gmark_rdf.errors import InputError


def test_file_and_folder(tmp_path: Path) -> None:
    frames = scenario_kit()
    write_kit(frames[20:], tmp_path / "b.jsonl.gz")
    write_kit(frames[:20], tmp_path / "a.jsonl.gz")
    assert load_kit_frames(tmp_path / "a.jsonl.gz") == frames[:20]
    assert load_kit_frames(tmp_path) == frames  # merged and ordered by scene, frame


def test_parse_kit_frame() -> None:
    f = parse_kit_frame(scenario_kit()[0])
    assert f.has_poses and f.pose_ego.shape == (4, 4) and f.boxes.shape == (5, 7)
    assert f.visible_to("1") == {2, 3, 4} and f.visible_to("ego") == {1, 2, 5}
    assert not parse_kit_frame(scenario_kit()[31]).has_poses


def test_errors(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="no such kit"):
        load_kit_frames(tmp_path / "none.jsonl.gz")
    with pytest.raises(InputError, match=r"no \.jsonl\.gz"):
        load_kit_frames(tmp_path)
    with gzip.open(tmp_path / "bad.jsonl.gz", "wt") as fh:
        fh.write(json.dumps(scenario_kit()[0]) + "\n[oops\n")
    with pytest.raises(InputError, match="line 2 is not JSON"):
        load_kit_frames(tmp_path / "bad.jsonl.gz")
    d = dict(scenario_kit()[0])
    d["poses"] = {"ego_lidar_to_world": [1.0] * 15, "cav1_lidar_to_world": None}
    d["objects"] = [{"id": 1, "x": "far"}]
    with pytest.raises(InputError) as err:
        parse_kit_frame(d, 7)
    assert {p.pointer for p in err.value.problems} == {
        "/7/objects/0/x",
        "/7/objects/0/y",
        "/7/objects/0/l",
        "/7/objects/0/w",
        "/7/objects/0/h",
        "/7/objects/0/yaw_rad",
        "/7/poses/ego_lidar_to_world",
    }


def _edited_kit(tmp_path: Path, edit, *, line: int = 5) -> Path:
    """scenario_kit with record ``line`` (1-based, file order) edited; file order is reversed so
    that a file line is not the record's position after sorting."""
    frames = [copy.deepcopy(f) for f in reversed(scenario_kit())]
    edit(frames[line - 1])
    path = tmp_path / "kit.jsonl.gz"
    write_kit(frames, path)
    return path


def _zero_pose(f: dict) -> None:
    f["poses"]["ego_lidar_to_world"] = [0.0] * 16


def _far_pose(f: dict) -> None:
    f["poses"]["cav1_lidar_to_world"][3] = 1e12


def _pose_gap(f: dict) -> None:
    f["poses"]["cav2_lidar_to_world"] = f["poses"].pop("cav1_lidar_to_world")


@pytest.mark.parametrize(
    ("edit", "pointer", "expected"),
    [
        (lambda f: f["objects"][0].update(x=float("nan")), "/objects/0/x", "finite"),
        (lambda f: f["objects"][0].update(y=1e300), "/objects/0", "within 1000 m"),
        (lambda f: f["objects"][0].update(x=800.0, y=800.0), "/objects/0", "within 1000 m"),
        (lambda f: f["objects"][0].update(l=-4), "/objects/0/l", "from 0 to 100"),
        (lambda f: f["objects"][0].update({"class": "tank"}), "/objects/0/class", "one of car"),
        (lambda f: f.update(frame="50"), "/frame", "integer >= 0"),
        (lambda f: f.update(scene_index=-1), "/scene_index", "integer >= 0"),
        (lambda f: f.update(visible_to=[1]), "/visible_to", "{ego: [ids]"),
        (lambda f: f["visible_to"].update(ego=["a"]), "/visible_to/ego", "integers"),
        (_zero_pose, "/poses/ego_lidar_to_world", "rigid"),
        (_far_pose, "/poses/cav1_lidar_to_world", "1e+07 m"),
        (_pose_gap, "/poses", "without a gap"),
        (lambda f: f.update(cav_object_ids=[1]), "/cav_object_ids", "{cav: object id}"),
    ],
)
def test_a_bad_record_is_named_by_file_line_scene_frame_and_field(
    tmp_path: Path, edit, pointer: str, expected: str
) -> None:
    path = _edited_kit(tmp_path, edit)  # line 5: scene 1, frame 0 (the file is reversed)
    with pytest.raises(InputError) as err:
        load_kit_frames(path)
    msg = str(err.value)
    assert msg.startswith(f"{path}:5 (scene ") and "frame " in msg and pointer in msg
    assert err.value.problems[0].pointer == pointer and expected in err.value.problems[0].expected


@pytest.mark.parametrize(
    "edit",
    [
        lambda f: f["objects"][0].update(l=0.0, h=0.0),  # the scene contract allows size 0
        lambda f: f["objects"][0].update({"class": None}),  # null: car, as when absent
        lambda f: f["visible_to"].update(ego=[float(i) for i in f["visible_to"]["ego"]]),
        lambda f: [f["poses"][k].__setitem__(3, f["poses"][k][3] + 6.4e6)  # ECEF-sized
                   for k in ("ego_lidar_to_world", "cav1_lidar_to_world")],
    ],
)
def test_records_the_contract_allows_are_read(tmp_path: Path, edit) -> None:
    frames = load_kit_frames(_edited_kit(tmp_path, edit))
    assert len(frames) == len(scenario_kit())
    parse_kit_frames(frames)


def test_the_error_names_the_scene_and_frame_of_the_line(tmp_path: Path) -> None:
    path = _edited_kit(tmp_path, lambda f: f["objects"][0].update(x=float("nan")), line=3)
    with pytest.raises(InputError, match=r"kit\.jsonl\.gz:3 \(scene 1, frame 2\): /objects/0/x"):
        load_kit_frames(path)


def test_a_repeated_scene_frame_names_both_lines(tmp_path: Path) -> None:
    frames = scenario_kit()
    write_kit([*frames, dict(frames[3], scene_name="other")], tmp_path / "dup.jsonl.gz")
    with pytest.raises(InputError, match=r"dup\.jsonl\.gz:38 \(scene 0, frame 3\) repeats the "
                       r"frame of .*dup\.jsonl\.gz:4\b"):
        load_kit_frames(tmp_path / "dup.jsonl.gz")


def test_unknown_visibility_is_read_but_flagged() -> None:
    frames = scenario_kit()
    assert parse_kit_frame(frames[0]).visibility_known
    for edit in ({"visible_to": None}, {"visibility_method": "unavailable"},
                 {"visible_to": {"ego": [1]}}):
        assert not parse_kit_frame({**frames[0], **edit}).visibility_known


def test_lines_nested_too_deeply_or_with_huge_integers_are_not_json(tmp_path: Path) -> None:
    import gzip

    for bad in ("[" * 100_000 + "]" * 100_000, '{"frame": 1' + "0" * 5000 + "}"):
        path = tmp_path / "k.jsonl.gz"
        with gzip.open(path, "wt") as fh:  # was a RecursionError / ValueError traceback
            fh.write(bad + "\n")
        with pytest.raises(InputError, match="line 1 is not JSON"):
            load_kit_frames(path)
