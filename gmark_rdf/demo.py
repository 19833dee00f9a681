"""``gmark demo``: one synthesized cooperative scene through the whole pipeline.

Synthesize (seeded) → build the KG → validate with every shape → store on disk → answer Q1–Q4
for every CAV by SPARQL → trace the first answer back to its detections and vehicles.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pyoxigraph as ox

from gmark_rdf.heads.retrieval import TASKS, answer_all_from_store
from gmark_rdf.pipeline import build_scene_graph, validate_scene_graph
from gmark_rdf.rdf import iri
from gmark_rdf.rdf.journal import open_store_folder
from gmark_rdf.rdf.sparql import load_query
from gmark_rdf.rdf.store import OxigraphStore, serialize_quads


def run_demo(*, seed: int = 7, agents: int = 2, out_dir: Path = Path("out/demo")) -> dict[str, Any]:
    from gmark_rdf.sim import synth_scene

    out_dir.mkdir(parents=True, exist_ok=True)
    raw = synth_scene(agents=agents, seed=seed, history=5)
    (out_dir / "scene.json").write_text(json.dumps(raw, indent=1))
    sg = build_scene_graph(raw)
    report, validate_ms = validate_scene_graph(sg, "full")
    (out_dir / "scene.trig").write_bytes(serialize_quads(sg.quads, "trig"))
    store = open_store_folder(out_dir / "store")
    try:
        store.put_scene(sg.scene.scene_id, sg.text)
        answers = {
            a.agent_id: {
                ans.task: ans.to_dict()
                for ans in answer_all_from_store(store, sg.scene.scene_id, a.agent_id, TASKS)
            }
            for a in sg.scene.agents
        }
        trace = _trace_first(store, sg.scene.scene_id, answers)
    finally:
        store.close()
    return {
        "scene_id": sg.scene.scene_id,
        "seed": seed,
        "counts": sg.counts(),
        "timings_ms": {**sg.timings_ms, "validate_ms": validate_ms},
        "validation": {"conforms": report.conforms, "violations": len(report.violations)},
        "files": {
            "scene": str(out_dir / "scene.json"),
            "graph": str(out_dir / "scene.trig"),
            "store": str(out_dir / "store"),
        },
        "answers": {
            agent: {t: a["answer"] for t, a in by_task.items()}
            for agent, by_task in answers.items()
        },
        "trace": trace,
    }


def _trace_first(store: OxigraphStore, scene_id: str, answers: dict[str, Any]) -> dict[str, Any]:
    for by_task in answers.values():
        for task in ("q3", "q4", "q1"):
            objects = [o for o in by_task[task]["objects"] if o["kind"] == "hypothesis"]
            if objects:
                h = objects[0]["iri"]
                rows = store.select(
                    load_query("trace_hypothesis"),
                    {"scene": ox.NamedNode(iri.scene_graph_iri(scene_id)), "h": ox.NamedNode(h)},
                )
                return {
                    "hypothesis": h,
                    "answer_task": task,
                    "rows": [
                        {
                            "observation": r["obsId"].value,
                            "reported_by": r["agentId"].value,
                            "confidence": float(r["obsConf"].value),
                            "perspective_of": r["viewAgentId"].value,
                            "visibility": r["vis"].value.rsplit("#", 1)[-1],
                        }
                        for r in rows
                    ],
                }
    return {}
