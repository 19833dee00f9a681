"""``gmark bench trust``: a lying partner's attack on every scene of a bench folder, how well the
KG's trust flags it, and what it does to every node's score with and without trust.

    run_trust_bench(bench_dir, attack, cfg, ...) -> dict (the ``trust.json`` report)

Per scene (``bench.attacks.attack_scene``, seeded by ``seed`` and the scene id) the KG of the
clean and of the attacked scene is built:

* ``recall``: flagged (``conflicts_ego_free_space``) among the attacked hypotheses — hypotheses
  of the attacked scene that an attacked observation supports and the ego does not; for ghosts
  also ``recall_free_space``, over the ghosts placed in ego-observed free space. ``remove``
  leaves nothing to flag (``recall`` is null): its cost shows in the scores only.
* ``n_requested_per_scene``: ``n`` (null for ``pose``, which moves everything); a scene with
  less room than that — free space for ghosts, real boxes of the liar to remove or shift — gets
  fewer: ``n_scenes_short`` counts them, ``n_attacked_observations`` is what was placed.
* ``false_flag_rate``: flagged among the honest partner-only hypotheses of the *clean* scenes —
  partner-only, confidence ≥ 0.3 (the candidates' threshold: below it a box is detector
  clutter), not the ego's own body (within 2 m of it). ``false_flag_rate_hidden`` over those of
  them occluded from the ego (the point of cooperation; 0 by construction, reported as a check).

Scores: the attacked scenes are written to a temporary copy of the bench folder (same questions
and manifest) and answered by ``bench.run.run_benchmark`` with the KG method twice, whatever
``cfg.trust`` says — *with trust* (``HeadsConfig.trust``, the default everywhere else): rule heads
drop flagged hypotheses from the Q1–Q4 candidates, learned heads get the trust ψ columns;
*without*: the rule candidates keep them, the learned heads get those columns masked to their
training medians. ``scores`` are keyed ``clean`` and ``attacked``, each ``with_trust`` /
``without_trust``, each ``nq1`` … ``nq9`` as in ``bench eval``'s report.
"""

from __future__ import annotations

import json
import shutil
import tempfile
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from gmark_rdf.bench.attacks import ATTACKS, AttackConfig, attack_scene
from gmark_rdf.bench.run import load_manifest, parse_bench_scene, read_bench_scene, run_benchmark
from gmark_rdf.errors import InputError
from gmark_rdf.heads.chain import HeadsConfig
from gmark_rdf.kg.model import EnrichedKG, Status, Visibility
from gmark_rdf.kg.pipeline import build_kg
from gmark_rdf.scene.parse import parse_scene

MIN_CONFIDENCE = 0.3
EGO_BODY_M = 2.0


def _ego(kg: EnrichedKG) -> int:
    return next(i for i, a in enumerate(kg.agents) if a.role == "ego")


def honest_partner_only(kg: EnrichedKG) -> np.ndarray:
    """(H,) partner-only hypotheses that are real boxes (confidence ≥ 0.3), not the ego's body."""
    ego = _ego(kg)
    out: np.ndarray = (
        (kg.status == Status.PARTNER_ONLY)
        & (kg.hypotheses.confidence >= MIN_CONFIDENCE)
        & (kg.distance_m[:, ego] >= EGO_BODY_M)
    )
    return out


def supported_by_obs(kg: EnrichedKG, obs_ids: set[str]) -> np.ndarray:
    """(H,) hypotheses one of ``obs_ids`` supports that the ego does not."""
    ids = [o.obs_id for o in kg.evidence.observations]
    hit = np.array([any(ids[m] in obs_ids for m in s) for s in kg.hypotheses.support], dtype=bool)
    out: np.ndarray = hit.reshape(len(kg)) & ~kg.supported_by[:, _ego(kg)]
    return out


def _rate(flags: list[bool]) -> float | None:
    return round(sum(flags) / len(flags), 4) if flags else None


def run_trust_bench(
    bench_dir: str | Path,
    attack: str,
    cfg: HeadsConfig,
    *,
    seed: int = 0,
    attack_cfg: AttackConfig | None = None,
    scores: bool = True,
) -> dict[str, Any]:
    """The ``trust.json`` report of one attack on ``bench_dir`` (see the module docstring)."""
    if attack not in ATTACKS:
        raise InputError(f"unknown attack {attack!r}; use one of {', '.join(ATTACKS)}")
    bench = Path(bench_dir)
    manifest = load_manifest(bench)
    attack_cfg = attack_cfg or AttackConfig()
    attacked_flags: list[bool] = []
    free_flags: list[bool] = []
    honest_flags: list[bool] = []
    hidden_flags: list[bool] = []
    n_attacked_obs = 0
    n_short = 0
    with tempfile.TemporaryDirectory(prefix="gmark-trust-") as tmp:
        copy = Path(tmp)
        for name in (manifest["questions"], "manifest.json"):
            shutil.copy(bench / name, copy / name)
        for s in manifest["scenes"]:
            raw = read_bench_scene(bench / s["file"])
            clean = build_kg(parse_bench_scene(bench / s["file"], raw))
            honest = honest_partner_only(clean)
            honest_flags += clean.conflicts_ego_free_space[honest].tolist()
            hidden = honest & (clean.visibility[:, _ego(clean)] == Visibility.OCCLUDED)
            hidden_flags += clean.conflicts_ego_free_space[hidden].tolist()
            att = attack_scene(raw, attack, seed, attack_cfg)
            n_attacked_obs += len(att.attacked_obs)
            n_short += attack != "pose" and len(att.attacked_obs) < attack_cfg.n
            if attack != "remove":
                kg = build_kg(parse_scene(att.scene))
                flagged = kg.conflicts_ego_free_space
                attacked_flags += flagged[supported_by_obs(kg, set(att.attacked_obs))].tolist()
                free_flags += flagged[supported_by_obs(kg, set(att.free_space_obs))].tolist()
            out = copy / s["file"]
            out.parent.mkdir(parents=True, exist_ok=True)
            out.write_text(json.dumps(att.scene), encoding="utf-8")
        report: dict[str, Any] = {
            "bench": str(bench),
            "attack": attack,
            "seed": seed,
            "attack_config": {
                k: getattr(attack_cfg, k) for k in attack_cfg.__dataclass_fields__
            },
            "heads": cfg.heads,
            "n_scenes": len(manifest["scenes"]),
            "n_requested_per_scene": attack_cfg.n if attack != "pose" else None,
            "n_scenes_short": n_short,
            "n_attacked_observations": n_attacked_obs,
            "n_attacked_hypotheses": len(attacked_flags),
            "recall": _rate(attacked_flags) if attack != "remove" else None,
            "n_honest_partner_only": len(honest_flags),
            "n_false_flags": sum(honest_flags),
            "false_flag_rate": _rate(honest_flags),
            "n_honest_hidden": len(hidden_flags),
            "false_flag_rate_hidden": _rate(hidden_flags),
        }
        if attack == "ghost" and attack_cfg.where == "free":
            report["n_free_space_ghosts"] = len(free_flags)
            report["recall_free_space"] = _rate(free_flags)
        if scores:
            report["scores"] = {
                "clean": _scores(bench, cfg),
                "attacked": _scores(copy, cfg),
            }
    return report


def _scores(bench: Path, cfg: HeadsConfig) -> dict[str, Any]:
    """Every node's score with and without trust (module docstring)."""
    return {
        name: run_benchmark(bench, "gmark", replace(cfg, trust=trust)).report.to_dict()
        for name, trust in (("with_trust", True), ("without_trust", False))
    }
