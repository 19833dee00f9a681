"""``synth_scene``: one plausible cooperative scene JSON from the simulator, in well under 1 s."""

from __future__ import annotations

import json
from dataclasses import replace
from typing import Any

from gmark_rdf.perception.detection import get_profile
from gmark_rdf.sim.config import SimConfig
from gmark_rdf.sim.kit import build_frame_record
from gmark_rdf.sim.to_scene import TRAJECTORY_STEPS, frame_to_scene
from gmark_rdf.sim.world import WorldConfig, simulate_scene

# A busy signalised intersection: parked cars and pedestrians occlude, partners cross or follow.
SYNTH_WORLD = WorldConfig(
    warmup_s=1.5,
    layout_weights=(("intersection", 1.0),),
    vehicles_per_lane_km=9.0,
    density_log_sigma=0.0,
    parked_occupancy=(0.25, 0.25),
    pedestrians_per_100m=1.5,
    cyclists_per_km=8.0,
    truck_share=0.1,
    bus_share=0.04,
    motorcycle_share=0.05,
)
MAX_TRIES = 6


def _is_plausible(scene: dict[str, Any]) -> bool:
    """Several classes and at least one object only a partner reports."""
    classes = {o["class"] for a in scene["agents"] for o in a["observations"]}
    ego_tracks = {o["track_id"].split("-t", 1)[-1] for o in scene["agents"][0]["observations"]}
    partner_only = any(
        o["track_id"].split("-t", 1)[-1] not in ego_tracks
        for a in scene["agents"][1:]
        for o in a["observations"]
    )
    return len(classes) >= 2 and partner_only


def synth_scene(
    *, agents: int = 2, seed: int = 0, history: int = 0, profile: str = "realistic"
) -> dict[str, Any]:
    """A seeded cooperative scene JSON (coordinates "ego") with ``agents`` CAVs.

    Simulates ``history + 1 + 30`` frames (the 30 give each CAV's 3 s planned trajectory) and
    converts the frame after the history with the named detection profile.
    """
    if agents < 1:
        raise ValueError("agents must be >= 1")
    det = get_profile(profile)
    cfg = replace(SimConfig(), world=SYNTH_WORLD)
    n_frames = history + 1 + TRAJECTORY_STEPS[-1]
    scene: dict[str, Any] = {}
    for attempt in range(MAX_TRIES):
        truth = simulate_scene(
            cfg=cfg.world,
            seed=seed * 7919 + attempt,
            n_frames=n_frames,
            n_cavs=max(agents, 2) if agents > 1 else 1,
        )
        records = [
            build_frame_record(
                truth,
                t,
                cfg=cfg,
                split="synth",
                scene_index=seed,
                scene_name=f"synth-{seed}",
                global_frame=t,
            )
            for t in range(n_frames)
        ]
        scene = frame_to_scene(
            records,
            history,
            profile=det,
            coordinates="ego",
            history=history,
            seed=seed,
            sensor=cfg.sensor,
            scene_id=f"synth-{seed}",
        )
        if agents == 1 or _is_plausible(scene):
            break
    plain: dict[str, Any] = json.loads(json.dumps(scene))
    return plain
