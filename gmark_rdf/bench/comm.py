"""``gmark bench comm``: what the V2X evidence message costs on the air, and that it changes no
answer.

    run_comm_bench(bench_dir, cfg, method="gmark") -> dict (comm.json)

Per sample (a scene file of the bench: one frame, its askers' questions):

* ``bytes_per_sample.message``: the UPER bytes of the partners' messages of the current frame
  (what partners transmit for the sample; the history frames were sent, and counted, as their
  own frames' messages); ``message_json``: the same messages as compact JSON (the decoded
  message in units, ``gmark msg inspect``'s form); ``scene_turtle``: the whole scene KG
  (hypotheses, perspectives, relations, temporal chains) as Turtle. Each as mean, p95, max;
  ``per_partner_message`` the same for each partner message alone.
* ``scores.direct``: every node's report (``bench eval``'s keys ``nq1`` … ``nq9``) answering
  from the scene files; ``scores.round_trip``: the same questions answered from the scenes
  rebuilt from their messages — every CAV's evidence of every frame (the ego's too, a
  stricter test than the partners' alone) encoded, then decoded; ``changed`` lists each
  (node, metric) whose value differs, ``equal`` says there is none.

Published per-frame figures beside ours (BENCHMARK.md, the papers): G-MARK 0.0159 MB of
"structured communication" (its fused scene as JSON), V2V-GoT 0.4068 MB, V2V4Real late fusion
(boxes only) 0.003 MB.
"""

from __future__ import annotations

import json
import math
import shutil
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any, Final

import numpy as np

from gmark_rdf.bench.run import load_manifest, read_bench_scene, run_benchmark
from gmark_rdf.comm.codec import decode_message, message_to_readable, peek_station_id
from gmark_rdf.comm.envelope import message_bytes, message_set_to_scene, scene_to_message_set
from gmark_rdf.heads.chain import HeadsConfig

PUBLISHED_MB_PER_FRAME: Final = {
    "g_mark_structured_communication": 0.0159,
    "v2v_got": 0.4068,
    "v2v4real_late_fusion": 0.003,
}
TARGET_BYTES_PER_PARTNER_MESSAGE: Final = 2000  # 0.002 MB (issue 12)


def compute_byte_stats(sizes: Sequence[int]) -> dict[str, float]:
    """mean, p95 (linear interpolation) and max of byte counts, with their number ``n``."""
    a = np.asarray(sizes, dtype=np.float64)
    if not len(a):
        return {"n": 0, "mean": math.nan, "p95": math.nan, "max": math.nan}
    return {"n": len(a), "mean": round(float(a.mean()), 1),
            "p95": round(float(np.percentile(a, 95)), 1), "max": float(a.max())}


def measure_sample(raw: dict[str, Any]) -> tuple[list[int], list[int], int, dict[str, Any]]:
    """(partner message bytes, the same as JSON, the scene KG as Turtle bytes, the scene
    rebuilt from every message) of one scene JSON."""
    from gmark_rdf.pipeline import build_scene_graph
    from gmark_rdf.rdf.store import serialize_quads

    env = scene_to_message_set(raw)
    current = message_bytes(env)[-1]
    partner = [(m, d) for m, d in enumerate(current)
               if peek_station_id(d) != env["ego_station_id"]]
    uper = [len(d) for _, d in partner]
    as_json = [len(json.dumps(message_to_readable(decode_message(d, f"#{m}"), len(d)),
                              separators=(",", ":"), ensure_ascii=False).encode())
               for m, d in partner]
    turtle = len(serialize_quads(build_scene_graph(raw).quads, "ttl"))
    return uper, as_json, turtle, message_set_to_scene(env)


def run_comm_bench(bench_dir: str | Path, cfg: HeadsConfig, method: str = "gmark"
                   ) -> dict[str, Any]:
    bench = Path(bench_dir)
    manifest = load_manifest(bench)
    per_sample: dict[str, list[int]] = {"message": [], "message_json": [], "scene_turtle": []}
    per_message: list[int] = []
    with tempfile.TemporaryDirectory(prefix="gmark-comm-") as tmp:
        rebuilt = Path(tmp)
        shutil.copy(bench / "manifest.json", rebuilt / "manifest.json")
        shutil.copy(bench / manifest["questions"], rebuilt / manifest["questions"])
        for s in manifest["scenes"]:
            raw = read_bench_scene(bench / s["file"])
            uper, as_json, turtle, scene = measure_sample(raw)
            per_sample["message"].append(sum(uper))
            per_sample["message_json"].append(sum(as_json))
            per_sample["scene_turtle"].append(turtle)
            per_message.extend(uper)
            out = rebuilt / s["file"]
            out.parent.mkdir(parents=True, exist_ok=True)
            out.write_text(json.dumps(scene), encoding="utf-8")
        direct = run_benchmark(bench, method, cfg).report.to_dict()
        round_trip = run_benchmark(rebuilt, method, cfg).report.to_dict()
    changed = compare_reports(direct, round_trip)
    stats = {k: compute_byte_stats(v) for k, v in per_sample.items()}
    worst = max(per_message, default=0)
    return {
        "bench": str(bench),
        "method": method,
        "heads": cfg.heads,
        "semantics": cfg.retrieval.semantics,
        "samples": len(manifest["scenes"]),
        "bytes_per_sample": stats,
        "per_partner_message": compute_byte_stats(per_message),
        "mb_per_sample": {k: round(v["mean"] / 1e6, 6) for k, v in stats.items()},
        "published_mb_per_frame": PUBLISHED_MB_PER_FRAME,
        "target_bytes_per_partner_message": TARGET_BYTES_PER_PARTNER_MESSAGE,
        "within_target": worst <= TARGET_BYTES_PER_PARTNER_MESSAGE,
        "scores": {"direct": direct, "round_trip": round_trip},
        "changed": changed,
        "equal": not changed,
    }


def compare_reports(a: dict[str, Any], b: dict[str, Any]) -> list[dict[str, Any]]:
    """Every (node, metric) whose value differs between two ``bench eval`` reports (NaN equals
    NaN)."""
    out = []
    for node in sorted(set(a) | set(b)):
        ma, mb = a.get(node, {}), b.get(node, {})
        if not (isinstance(ma, dict) and isinstance(mb, dict)):
            if ma != mb:
                out.append({"node": node, "metric": None, "direct": ma, "round_trip": mb})
            continue
        for key in sorted(set(ma) | set(mb)):
            x, y = ma.get(key), mb.get(key)
            same = x == y or (isinstance(x, float) and isinstance(y, float)
                              and math.isnan(x) and math.isnan(y))
            if not same:
                out.append({"node": node, "metric": key, "direct": x, "round_trip": y})
    return out


def format_comm_summary(result: dict[str, Any]) -> str:
    """A few lines for the terminal."""
    lines = [f"{result['bench']}: {result['samples']} samples, {result['method']} "
             f"({result['heads']} heads, {result['semantics']})",
             "bytes per sample      mean      p95      max"]
    for k, v in result["bytes_per_sample"].items():
        lines.append(f"  {k:<16} {v['mean']:>9} {v['p95']:>8} {v['max']:>8}")
    pm = result["per_partner_message"]
    lines.append(f"per partner message: mean {pm['mean']} B, max {pm['max']} B "
                 f"(target <= {TARGET_BYTES_PER_PARTNER_MESSAGE} B: "
                 f"{'met' if result['within_target'] else 'MISSED'})")
    lines.append("published MB per frame: " + ", ".join(
        f"{k} {v}" for k, v in PUBLISHED_MB_PER_FRAME.items()))
    lines.append("round trip: " + ("every node's score unchanged" if result["equal"] else
                                   f"{len(result['changed'])} metric(s) changed"))
    return "\n".join(lines)


