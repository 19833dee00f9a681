"""Benchmark builder: one simulated kit -> scene JSON files + V2V-GoT questions + manifest.

    make_benchmark(kit_path, out_dir, *, profile="realistic", rules="official", seed=0,
                   history=5) -> dict (the manifest written)

``out_dir`` receives

* ``scenes/<scene>_<frame>.json``: one scene JSON (SCENE_FORMAT.md v1, ego coordinates) per frame
  that has questions, made by ``gmark_rdf.sim.to_scene.frame_to_scene`` with the detection
  profile applied (per-CAV detections, partner latency and pose error, track ids, velocities,
  planned trajectories) and ``history`` earlier frames; the same files can be posted to the
  service;
* ``questions.json``: NQ1–NQ9 records by the generator (``bench/generate.py``) with ``rules``;
* ``manifest.json``: kit path and sha256, profile, rules, seed, history, counts and the skipped
  frames, and the table mapping (scenario_index, local_timestamp_index) to each scene file.

The kit must be one file (a split): the generator and the scenes key frames by scene index,
which restarts in every split file.
"""

from __future__ import annotations

import hashlib
import json
from collections import Counter
from pathlib import Path
from typing import Any

from gmark_rdf.bench.generate import generate_question_set
from gmark_rdf.bench.kit import load_kit_frames
from gmark_rdf.bench.records import save_questions
from gmark_rdf.errors import InputError
from gmark_rdf.perception.detection import get_profile
from gmark_rdf.sim.to_scene import frame_to_scene

MANIFEST_VERSION = "bench-1"


def compute_sha256(path: Path) -> str:
    h = hashlib.sha256()
    with path.open("rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def scene_file_name(scene_index: int, frame: int) -> str:
    return f"s{scene_index:03d}_f{frame:05d}.json"


def make_benchmark(
    kit_path: str | Path,
    out_dir: str | Path,
    *,
    profile: str = "realistic",
    rules: str = "official",
    seed: int = 0,
    history: int = 5,
) -> dict[str, Any]:
    kit = Path(kit_path)
    if kit.is_dir():
        raise InputError(
            f"{kit} is a folder; pass one split file (e.g. {kit / 'val.jsonl.gz'}): scene "
            "indices restart in every split"
        )
    if history < 0:
        raise InputError(f"history must be >= 0 frames, got {history}")
    det = get_profile(profile)
    frames = load_kit_frames(kit)
    qs = generate_question_set(frames, rules=rules)
    out = Path(out_dir)
    (out / "scenes").mkdir(parents=True, exist_ok=True)
    save_questions(qs.records, out / "questions.json")

    by_scene: dict[int, list[dict[str, Any]]] = {}
    for f in frames:
        by_scene.setdefault(int(f["scene_index"]), []).append(f)
    wanted = sorted({(r.scenario_index, r.local_timestamp_index) for r in qs.records})
    table = []
    for scene_index, local in wanted:
        records = by_scene[scene_index]
        first = int(records[0]["frame"])
        t = local  # records are ordered by frame from the first one (generator's local index)
        scene = frame_to_scene(records, t, profile=det, history=history, seed=seed)
        name = scene_file_name(scene_index, first + local)
        (out / "scenes" / name).write_text(json.dumps(scene), encoding="utf-8")
        table.append(
            {
                "scenario_index": scene_index,
                "local_timestamp_index": local,
                "frame": first + local,
                "scene_id": scene["scene_id"],
                "file": f"scenes/{name}",
            }
        )
    used = set(wanted)
    skipped = [
        {"scenario_index": int(f["scene_index"]), "frame": int(f["frame"])}
        for f in frames
        if (
            int(f["scene_index"]),
            int(f["frame"]) - int(by_scene[int(f["scene_index"])][0]["frame"]),
        )
        not in used
    ]
    manifest: dict[str, Any] = {
        "version": MANIFEST_VERSION,
        "kit": {"path": str(kit.resolve()), "sha256": compute_sha256(kit)},
        "profile": det.name,
        "rules": rules,
        "seed": seed,
        "history_frames": history,
        "counts": {
            "kit_frames": qs.n_frames,
            "frames_used": qs.n_frames_used,
            "frames_skipped": qs.n_frames_skipped,
            "scenes_written": len(table),
            "questions": len(qs.records),
            "per_node": {
                f"nq{n}": c for n, c in sorted(Counter(r.node for r in qs.records).items())
            },
        },
        "skipped_frames": skipped,
        "questions": "questions.json",
        "scenes": table,
    }
    (out / "manifest.json").write_text(json.dumps(manifest, indent=2), encoding="utf-8")
    return manifest
