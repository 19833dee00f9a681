"""Model files of the learned heads: JSON, never pickle, checked against the code that reads them.

One file holds every learned head of one method under one answer semantics
(``<method>-<semantics>.json``): the trees (``heads.learned.forest``), thresholds, the feature
names of each head, the library versions it was trained with, how it was trained (seed, data
recipe), and ``code_hash`` — a SHA-256 over the feature and candidate code and the SPARQL
queries. Loading a file whose feature names or code hash differ from this installation's is an
error that says how to rebuild it (``gmark train``): features computed by other code would be
read by trees that expect something else. Library versions are recorded, not enforced: the
trees are evaluated by numpy code of this package, not by scikit-learn.

Files are written with sorted keys and Python's shortest float repr, so ``gmark train`` with the
same seed, data and library versions writes the same bytes.
"""

from __future__ import annotations

import hashlib
import json
import platform
from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import cache
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np

from gmark_rdf.errors import ConfigError
from gmark_rdf.heads.learned import control, motion, notability, retrieval, trajectory
from gmark_rdf.heads.learned.control import ControlModel
from gmark_rdf.heads.learned.forest import TreeEnsemble
from gmark_rdf.heads.learned.motion import MotionModel
from gmark_rdf.heads.learned.notability import NotabilityModel
from gmark_rdf.heads.learned.retrieval import RetrievalModel
from gmark_rdf.heads.learned.trajectory import TrajectoryModel
from gmark_rdf.resources import resource_dir

FORMAT = "gmark-heads/1"
MODELS_DIR = Path(__file__).parent / "models"
#: the code whose output the trees read: a change here needs retrained models
HASHED_MODULES = (
    "heads/learned/features.py",
    "heads/learned/retrieval.py",
    "heads/learned/motion.py",
    "heads/learned/notability.py",
    "heads/learned/control.py",
    "heads/learned/trajectory.py",
    "heads/candidates.py",
    "heads/objects.py",
    "heads/motion.py",
    "heads/control.py",
    "heads/trajectory.py",
    "kg/features.py",
    "kg/temporal.py",
    "kg/trust.py",
    "qa/geometry.py",
    "qa/classes.py",
    "qa/rules.py",
)
#: queries no learned head reads (every other ``queries/*.rq`` is hashed): the flagged
#: hypotheses the *rule* heads leave out; the learned heads see trust as ψ columns (kg/trust.py)
UNHASHED_QUERIES = frozenset({"untrusted.rq"})
FEATURE_NAMES: Mapping[str, tuple[str, ...]] = {
    "retrieval": retrieval.FEATURES,
    "motion": motion.FEATURES,
    "notability": notability.FEATURES,
    "control": control.FEATURES,
    "trajectory": trajectory.FEATURES,
}


@cache
def code_hash() -> str:
    """SHA-256 of the hashed modules and the ``queries/*.rq`` but ``UNHASHED_QUERIES`` (line
    endings normalised)."""
    root = Path(__file__).resolve().parents[2]
    h = hashlib.sha256()
    queries = [q for q in resource_dir("queries").glob("*.rq") if q.name not in UNHASHED_QUERIES]
    files = [root / m for m in HASHED_MODULES] + sorted(queries)
    for path in files:
        h.update(path.name.encode())
        h.update(path.read_bytes().replace(b"\r\n", b"\n"))
    return h.hexdigest()


def library_versions() -> dict[str, str]:
    out = {"python": platform.python_version()}
    for dist in ("gmark-rdf", "numpy", "scikit-learn", "scipy"):
        try:
            out[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            out[dist] = "not installed"
    return out


@dataclass(frozen=True, slots=True, kw_only=True)
class HeadModels:
    """The learned heads of one method and semantics (a head left out answers by its rule)."""

    method: str
    semantics: str
    retrieval: RetrievalModel | None = None
    motion: MotionModel | None = None
    notability: NotabilityModel | None = None
    control: ControlModel | None = None
    trajectory: TrajectoryModel | None = None
    training: Mapping[str, Any] = field(default_factory=dict)
    #: per head, each feature's median over its training rows (ablations put it in a column)
    medians: Mapping[str, tuple[float, ...]] = field(default_factory=dict)

    def median_row(self, head: str) -> np.ndarray | None:
        m = self.medians.get(head)
        return None if m is None else np.asarray(m, dtype=np.float64)

    def to_dict(self) -> dict[str, Any]:
        heads: dict[str, Any] = {}
        if self.retrieval is not None:
            heads["retrieval"] = {
                "features": list(retrieval.FEATURES),
                "thresholds": dict(sorted(self.retrieval.thresholds.items())),
                "accept": self.retrieval.ensemble.to_dict(),
            }
        if self.motion is not None:
            heads["motion"] = {
                "features": list(motion.FEATURES),
                "along": self.motion.along.to_dict(),
                "across": self.motion.across.to_dict(),
                "action": self.motion.action.to_dict(),
                "action_threshold": self.motion.action_threshold,
            }
        if self.notability is not None:
            heads["notability"] = {
                "features": list(notability.FEATURES),
                "threshold": self.notability.threshold,
                "notable": self.notability.ensemble.to_dict(),
            }
        if self.control is not None:
            heads["control"] = {
                "features": list(control.FEATURES),
                "speed": self.control.speed.to_dict(),
                "steering": self.control.steering.to_dict(),
                "speed_threshold": self.control.speed_threshold,
                "steering_threshold": self.control.steering_threshold,
            }
        if self.trajectory is not None:
            heads["trajectory"] = {
                "features": list(trajectory.FEATURES),
                "threshold": self.trajectory.threshold,
                "collision": self.trajectory.collision.to_dict(),
            }
        for name, med in self.medians.items():
            heads[name]["medians"] = [float(v) for v in med]
        return {
            "format": FORMAT,
            "method": self.method,
            "semantics": self.semantics,
            "code_hash": code_hash(),
            "versions": library_versions(),
            "training": dict(self.training),
            "heads": heads,
        }


def save_models(models: HeadModels, path: str | Path) -> Path:
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    text = json.dumps(models.to_dict(), sort_keys=True, separators=(",", ":")) + "\n"
    out.write_text(text, encoding="utf-8")
    return out


def default_model_path(method: str, semantics: str) -> Path:
    return MODELS_DIR / f"{method}-{semantics}.json"


def load_models(path: str | Path) -> HeadModels:
    """A model file; ConfigError naming the file and the fix when it does not fit this code."""
    p = Path(path)
    try:
        d = json.loads(p.read_text(encoding="utf-8"))
    except OSError as exc:
        raise ConfigError(f"cannot read the model file {p}: {exc.strerror}") from exc
    except (ValueError, RecursionError) as exc:  # RecursionError: nested too deeply
        raise ConfigError(f"{p} is not a gmark model file (not JSON: {exc})") from exc
    if not isinstance(d, dict) or d.get("format") != FORMAT:
        raise ConfigError(f"{p} is not a gmark model file (format {FORMAT!r} expected)")
    rebuild = "rebuild it with `gmark train` (see README, 'Learned heads')"
    if d.get("code_hash") != code_hash():
        raise ConfigError(
            f"{p} was trained with other feature or query code (code hash "
            f"{str(d.get('code_hash'))[:12]}…, this installation {code_hash()[:12]}…); {rebuild}"
        )
    heads = d.get("heads", {})
    if not isinstance(heads, dict) or not all(isinstance(h, dict) for h in heads.values()):
        raise ConfigError(f"{p} is not a valid gmark model file (heads: {{name: head}}); {rebuild}")
    for name, head in heads.items():
        want = FEATURE_NAMES.get(name)
        if want is None:
            raise ConfigError(f"{p} holds an unknown head {name!r}; {rebuild}")
        if tuple(head.get("features", ())) != want:
            raise ConfigError(
                f"{p}: the {name} head's feature names differ from this code; {rebuild}"
            )
    try:
        return _models_of(d, heads)
    except (KeyError, TypeError, ValueError, IndexError, AttributeError) as exc:  # hand-edited
        raise ConfigError(f"{p} is not a valid gmark model file ({exc!r}); {rebuild}") from exc


def _models_of(d: dict[str, Any], heads: dict[str, Any]) -> HeadModels:
    ret, mot = heads.get("retrieval"), heads.get("motion")
    nota, ctl, traj = heads.get("notability"), heads.get("control"), heads.get("trajectory")

    def ens(name: str, e: dict[str, Any]) -> TreeEnsemble:
        return TreeEnsemble.from_dict(e, n_features=len(FEATURE_NAMES[name]))

    return HeadModels(
        method=str(d["method"]),
        semantics=str(d["semantics"]),
        retrieval=None
        if ret is None
        else RetrievalModel(
            ensemble=ens("retrieval", ret["accept"]),
            thresholds={k: float(v) for k, v in ret["thresholds"].items()},
        ),
        motion=None
        if mot is None
        else MotionModel(
            along=ens("motion", mot["along"]),
            across=ens("motion", mot["across"]),
            action=ens("motion", mot["action"]),
            action_threshold=float(mot["action_threshold"]),
        ),
        notability=None
        if nota is None
        else NotabilityModel(
            ensemble=ens("notability", nota["notable"]), threshold=float(nota["threshold"])
        ),
        control=None
        if ctl is None
        else ControlModel(
            speed=ens("control", ctl["speed"]),
            steering=ens("control", ctl["steering"]),
            speed_threshold=float(ctl["speed_threshold"]),
            steering_threshold=float(ctl["steering_threshold"]),
        ),
        trajectory=None
        if traj is None
        else TrajectoryModel(
            collision=ens("trajectory", traj["collision"]), threshold=float(traj["threshold"])
        ),
        training=d.get("training", {}),
        medians={
            name: tuple(float(v) for v in head["medians"])
            for name, head in heads.items()
            if "medians" in head
        },
    )
