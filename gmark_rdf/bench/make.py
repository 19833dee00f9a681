"""Benchmark builder: one kit file (simulated, or real with poses) -> scene JSON files +
V2V-GoT questions + manifest.

    make_benchmark(kit_path, out_dir, *, profile="realistic", rules="official", seed=0,
                   history=5, min_history=0) -> dict (the manifest written)

``out_dir`` receives

* ``scenes/<scene>_<frame>.json``: one scene JSON (SCENE_FORMAT.md v1, ego coordinates) per frame
  that has questions, made by ``gmark_rdf.sim.to_scene.frame_to_scene`` with the detection
  profile applied (per-CAV detections, partner latency and pose error, track ids, velocities,
  planned trajectories) and up to ``history`` earlier frames; the same files can be posted to the
  service;
* ``questions.json``: NQ1–NQ9 records by the generator (``bench/generate.py``) with ``rules``;
* ``manifest.json``: kit path, sha256 and source (real V2V4Real or simulated, from what the
  kit's frames declare: ``bench.kit.compute_kit_source``), profile, rules, seed, history, counts,
  the skipped frames with their reason, and the table mapping (scenario_index,
  local_timestamp_index) to each scene file.

Every frame that can be built is built; every other kit frame is skipped with one reason:

* ``no_pose``: the frame has no CAV poses (the real train split; frames of a real test kit
  outside the released records);
* ``no_future_window``: it has poses but one of the 30 frames after it (3 s) is missing or has
  none, so there is no question to ask;
* ``no_visibility``: it has its 3 s window but cannot say what CAV_EGO and CAV_1 perceive
  (``visibility_method`` ``unavailable``, or no ``visible_to`` list for one of them), so neither
  the answers nor the detections would mean anything;
* ``no_history``: it has questions but fewer than ``min_history`` consecutive earlier frames
  with poses (its questions are left out too, and the ids renumbered per node).

A scene draws its history, partner latency and velocities only from frames with poses next to it
(``to_scene.compute_pose_run``): a frame after a pose gap is built like the first frame of a
scene (shorter history, counted in ``history_truncated``). A kit where no frame can be built is
an input error, with the counts, and nothing is written.

The kit must be one file (a split): the generator and the scenes key frames by scene index,
which restarts in every split file.
"""

from __future__ import annotations

import hashlib
import json
from collections import Counter
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

from gmark_rdf.bench.generate import QuestionSet, generate_question_set, no_usable_frame_error
from gmark_rdf.bench.kit import JsonDict, compute_kit_source, load_kit_frames
from gmark_rdf.bench.records import QARecord, save_questions
from gmark_rdf.errors import InputError
from gmark_rdf.perception.detection import get_profile
from gmark_rdf.sim.to_scene import compute_pose_run, frame_to_scene

MANIFEST_VERSION = "bench-2"
SKIP_NO_HISTORY = "no_history"


def compute_sha256(path: Path) -> str:
    h = hashlib.sha256()
    with path.open("rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def scene_file_name(scene_index: int, frame: int) -> str:
    return f"s{scene_index:03d}_f{frame:05d}.json"


def _renumber(records: Sequence[QARecord]) -> list[QARecord]:
    """Ids restarting at 0 per node, in order (after frames were left out)."""
    next_ids: Counter[int] = Counter()
    out = []
    for r in records:
        out.append(replace(r, id=next_ids[r.node]))
        next_ids[r.node] += 1
    return out


def _plan(
    frames: Sequence[JsonDict], qs: QuestionSet, min_history: int
) -> tuple[list[tuple[list[JsonDict], int, int]], list[dict[str, Any]]]:
    """(scene records, index, earlier frames with poses) per frame to build, and the skipped
    frames of the kit (generator reasons, plus ``no_history``), ordered by (scene, frame)."""
    by_scene: dict[int, list[JsonDict]] = {}
    for f in frames:
        by_scene.setdefault(int(f["scene_index"]), []).append(f)
    wanted = sorted({(r.scenario_index, r.local_timestamp_index) for r in qs.records})
    build, skipped = [], []
    for scene_index, frame in wanted:
        records = by_scene[scene_index]
        t = next(i for i, r in enumerate(records) if int(r["frame"]) == frame)
        earlier = t - compute_pose_run(records, t)[0]
        if earlier < min_history:
            skipped.append(
                {"scenario_index": scene_index, "frame": frame, "reason": SKIP_NO_HISTORY}
            )
        else:
            build.append((records, t, earlier))
    skipped += [
        {"scenario_index": s.scenario_index, "frame": s.frame, "reason": s.reason}
        for s in qs.skipped
    ]
    skipped.sort(key=lambda s: (s["scenario_index"], s["frame"]))
    return build, skipped


def _skip_counts(skipped: Sequence[dict[str, Any]], reasons: Sequence[str]) -> dict[str, int]:
    counts = dict.fromkeys(reasons, 0)
    for s in skipped:
        counts[s["reason"]] += 1
    return counts


def make_benchmark(
    kit_path: str | Path,
    out_dir: str | Path,
    *,
    profile: str = "realistic",
    rules: str = "official",
    seed: int = 0,
    history: int = 5,
    min_history: int = 0,
) -> dict[str, Any]:
    kit = Path(kit_path)
    if kit.is_dir():
        raise InputError(
            f"{kit} is a folder; pass one split file (e.g. {kit / 'val.jsonl.gz'}): scene "
            "indices restart in every split"
        )
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise InputError(f"seed must be an integer >= 0 (it seeds the detections), got {seed!r}")
    if history < 0:
        raise InputError(f"history must be >= 0 frames, got {history}")
    if not 0 <= min_history <= history:
        raise InputError(f"min_history must be 0..history ({history}) frames, got {min_history}")
    det = get_profile(profile)
    frames = load_kit_frames(kit)
    qs = generate_question_set(frames, rules=rules)
    build, skipped = _plan(frames, qs, min_history)
    reasons = (*qs.skipped_by_reason(), SKIP_NO_HISTORY)
    counts_skipped = _skip_counts(skipped, reasons)
    if not build:
        raise no_usable_frame_error(kit, len(frames), counts_skipped)
    kept = {(records[t]["scene_index"], records[t]["frame"]) for records, t, _ in build}
    questions = _renumber(
        [r for r in qs.records if (r.scenario_index, r.local_timestamp_index) in kept]
    )
    out = Path(out_dir)
    (out / "scenes").mkdir(parents=True, exist_ok=True)
    save_questions(questions, out / "questions.json")

    table = []
    for records, t, earlier in build:
        scene_index, frame = int(records[t]["scene_index"]), int(records[t]["frame"])
        scene = frame_to_scene(records, t, profile=det, history=history, seed=seed)
        name = scene_file_name(scene_index, frame)
        (out / "scenes" / name).write_text(json.dumps(scene), encoding="utf-8")
        table.append(
            {
                "scenario_index": scene_index,
                "local_timestamp_index": frame,
                "frame": frame,
                "scene_id": scene["scene_id"],
                "file": f"scenes/{name}",
                "history_frames": min(history, earlier),
            }
        )
    manifest: dict[str, Any] = {
        "version": MANIFEST_VERSION,
        "kit": {
            "path": str(kit.resolve()),
            "sha256": compute_sha256(kit),
            "source": compute_kit_source(frames).to_dict(),
        },
        "profile": det.name,
        "rules": rules,
        "seed": seed,
        "history_frames": history,
        "min_history_frames": min_history,
        "counts": {
            "kit_frames": qs.n_frames,
            "frames_used": len(table),
            "frames_skipped": len(skipped),
            "skipped": counts_skipped,
            "history_truncated": sum(1 for _, _, e in build if e < history),
            "scenes_written": len(table),
            "questions": len(questions),
            "per_node": {
                f"nq{n}": c for n, c in sorted(Counter(r.node for r in questions).items())
            },
        },
        "skipped_frames": skipped,
        "questions": "questions.json",
        "scenes": table,
    }
    (out / "manifest.json").write_text(json.dumps(manifest, indent=2), encoding="utf-8")
    return manifest
