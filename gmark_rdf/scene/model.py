"""The canonical scene: plain typed dataclasses, every position already in the ego frame.

Frames and units: metres, seconds, radians; x forward, and (as in V2V4Real) y > 0 to the right,
with a positive yaw turning from +x toward +y. Everything inside the pipeline is in the frame
of the ego vehicle at the scene's timestamp, whatever ``coordinates`` the input used.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Hashable
from dataclasses import dataclass, field
from typing import Final, Literal, TypeVar, cast

import numpy as np
import numpy.typing as npt

from gmark_rdf.scene.schema import CLASSES as CLASSES  # re-exported: defined with the schema

FloatArray = npt.NDArray[np.float64]
_T = TypeVar("_T")


# Box size (length, width, height) in metres used when an observation gives none.
DEFAULT_SIZE_M: Final[dict[str, tuple[float, float, float]]] = {
    "car": (4.6, 1.9, 1.6),
    "truck": (8.0, 2.5, 3.2),
    "bus": (12.0, 2.6, 3.2),
    "motorcycle": (2.2, 0.8, 1.4),
    "bicycle": (1.8, 0.6, 1.5),
    "pedestrian": (0.6, 0.6, 1.7),
    "unknown": (1.0, 1.0, 1.0),
}

# Footprint of a CAV's own body when it acts as an occluder for another CAV.
AGENT_BODY_SIZE_M: Final[tuple[float, float]] = (4.6, 1.9)

DEFAULT_SENSOR_RANGE_M: Final[float] = 100.0
DEFAULT_TRAJECTORY_DT_S: Final[float] = 0.5

Role = Literal["ego", "partner"]
Coordinates = Literal["ego", "agent"]


@dataclass(frozen=True, slots=True, kw_only=True)
class Pose2D:
    """Pose of an agent in the ego frame: ``ego_T_agent`` maps agent-frame points into it."""

    x_m: float
    y_m: float
    yaw_rad: float

    def to_ego(self, xy: FloatArray) -> FloatArray:
        """Map (N, 2) agent-frame points into the ego frame."""
        c, s = math.cos(self.yaw_rad), math.sin(self.yaw_rad)
        rot = np.array([[c, -s], [s, c]])
        out: FloatArray = np.asarray(xy, dtype=np.float64) @ rot.T + np.array([self.x_m, self.y_m])
        return out

    def rotate(self, vec: tuple[float, float]) -> tuple[float, float]:
        c, s = math.cos(self.yaw_rad), math.sin(self.yaw_rad)
        return (c * vec[0] - s * vec[1], s * vec[0] + c * vec[1])


def observer_range(x_m: float, y_m: float, pose: Pose2D) -> float:
    """Distance (m) from ``pose`` to the point (ego frame): ``Observation.range_m``."""
    return math.dist((x_m, y_m), (pose.x_m, pose.y_m))


@dataclass(frozen=True, slots=True, kw_only=True)
class Observation:
    """One detection reported by one agent, in the ego frame."""

    obs_id: str
    agent_id: str
    cls: str
    x_m: float
    y_m: float
    z_m: float
    length_m: float
    width_m: float
    height_m: float
    yaw_rad: float
    confidence: float
    velocity_mps: tuple[float, float] | None = None
    track_id: str | None = None
    flags: tuple[str, ...] = ()
    #: distance (m) from the observing agent's position to the box, both as of the frame time
    #: (after latency compensation): the range the detector measured at, which sets its position
    #: noise (``kg.associate``). Derived when parsing (``observer_range``), not a JSON field; it
    #: stays with the observation when a question moves its agent (``scene.edit``), and the
    #: scene graph records it (``gmark:measuredRange``).
    range_m: float


@dataclass(frozen=True, slots=True, kw_only=True)
class Agent:
    """A connected vehicle: its pose, motion, sensor and plan, and what it observed."""

    agent_id: str
    role: Role
    pose: Pose2D
    velocity_mps: tuple[float, float] | None
    sensor_range_m: float
    planned_trajectory: FloatArray  # (K, 2) waypoints in the ego frame, metres; K may be 0
    trajectory_dt_s: float
    observations: tuple[Observation, ...]
    timestamp_s: float  # of the agent's message; after parsing, the frame's time
    latency_s: float = 0.0  # how far the message was brought forward (scene.latency)


@dataclass(frozen=True, slots=True, kw_only=True)
class Frame:
    """What all agents reported at one timestamp."""

    timestamp_s: float
    agents: tuple[Agent, ...]

    @property
    def ego(self) -> Agent:
        return next(a for a in self.agents if a.role == "ego")

    def agent(self, agent_id: str) -> Agent:
        for a in self.agents:
            if a.agent_id == agent_id:
                return a
        raise KeyError(agent_id)


@dataclass(frozen=True, slots=True, kw_only=True)
class Scene:
    """One scene: the current frame, optional older frames (oldest first), all in its ego frame."""

    scene_id: str
    coordinates: Coordinates
    current: Frame
    history: tuple[Frame, ...] = field(default=())
    # work computed from this scene object alone (``derived``): not part of its value
    _derived: dict[Hashable, object] = field(
        default_factory=dict, init=False, repr=False, compare=False
    )

    def derived(self, key: Hashable, make: Callable[[Scene], _T]) -> _T:
        """``make(self)``, computed on the first call with ``key`` and kept with this scene
        object, so everything that holds the scene shares it (every question's view of one frame:
        ``kg.pipeline.track_hypotheses``). A scene is immutable, so what was derived from it stays
        valid; an edited copy (``scene.edit``, ``dataclasses.replace``) is another object and
        starts with nothing derived. ``key`` must name ``make`` and every parameter it closes
        over; the result is never shared with another scene object."""
        if key not in self._derived:
            self._derived[key] = make(self)
        return cast(_T, self._derived[key])

    @property
    def timestamp_s(self) -> float:
        return self.current.timestamp_s

    @property
    def agents(self) -> tuple[Agent, ...]:
        return self.current.agents

    @property
    def ego(self) -> Agent:
        return self.current.ego

    @property
    def observations(self) -> tuple[Observation, ...]:
        return tuple(o for a in self.current.agents for o in a.observations)
