"""Kit reading: single file, folder, malformed frames."""

from __future__ import annotations

import gzip
from pathlib import Path

import pytest
from bench_kits import scenario_kit, write_kit

from gmark_rdf.bench.kit import load_kit_frames, parse_kit_frame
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
        fh.write("{}\n[oops\n")
    with pytest.raises(InputError, match="line 2 is not JSON"):
        load_kit_frames(tmp_path / "bad.jsonl.gz")
    d = dict(scenario_kit()[0])
    d["poses"] = {"ego_lidar_to_world": [1.0] * 15, "cav1_lidar_to_world": None}
    d["objects"] = [{"id": 1, "x": "far"}]
    with pytest.raises(InputError) as err:
        parse_kit_frame(d, 7)
    assert {p.pointer for p in err.value.problems} == {
        "/7/objects/0",
        "/7/poses/ego_lidar_to_world",
    }
