"""Simulated participants: observer models that rank the objects after each section of a motion.

An observer has seen the gripper move along ``seen_path`` (the samples from the start S to the
section cut Q) over a table of ``goals`` and ranks the goals.  Two observer models:

``"goal_inference"`` (the default observer)
    Dragan et al. (HRI 2013): the belief in goal G after the path S -> Q is

        P(G | S -> Q)  proportional to  P(G) exp(-beta (C(S -> Q) + V_G(Q))) / exp(-beta V_G(S)),

    with C(S -> Q) the length of the path seen so far and V_G the straight-line distance to G
    (the cost of the best path from a point to G).  C is the same for every goal and cancels in
    the normalisation; it is kept so the exponent is Dragan's.  This is the default observer
    because it is neither planner's own objective: Bodden et al.'s planner optimises the
    point-position heuristic below, so observers using that heuristic would flatter it.
``"point_position"``
    The heuristic of Bodden et al.'s planner: the observer extrapolates nothing and takes the
    *last point seen* (the cut Q) as the prediction; goal G scores -beta d(Q, G), with d the x-y
    distance on the table (no velocity term: the study's planner uses point position).

Both models give, per goal, an *evidence* E_G that does not depend on the observer (the exponent
per unit beta: V_G(S) - C(S -> Q) - V_G(Q), or -d(Q, G)); an observer's log-scores are
beta E_G + log P(G), normalised.  ``observer_evidence`` computes E, ``goal_log_probabilities``
and ``point_position_log_scores`` the normalised log-scores.

Views.  ``view="3d"`` measures in the caller's frame (metres).  ``view="camera"`` first projects
the path and the goals into the participant's image (``ObserverCamera``: a pinhole camera at
``position`` looking at ``look_at``, image up = +z as in the study's viewer, vertical field of
view ``fov_y_deg``) and measures in *normalised image coordinates*: the image centre is (0, 0)
and its top edge at y = 1 (so its sides at x = +-aspect; x right, y up; the aspect ratio never
matters because both axes share the unit).  Depth is lost there, as it is for a participant in
front of a screen.  The caller passes points and camera in the same frame: e.g. the base frame
for ``Trajectory.p_base_gripper`` and ``Layout.positions``, so a camera of the study definition
(world frame) needs its z lowered by ``planners.BASE_HEIGHT_IN_WORLD``.  beta is per metre in
the 3-D view and per normalised image unit in the camera view.

Participants.  A participant is an observer with a beta of their own (log-normal: median
``beta_median``, log-standard deviation ``beta_spread``) and a lapse probability: each of their
rankings is, with that probability, uniformly random.  A ranking is drawn from the
Plackett-Luce model over the log-scores at a ``temperature`` (Gumbel-top-k: sort
log-scores + temperature * Gumbel noise): temperature 1 draws rank 1 from the observer's belief
itself, each following rank from the belief over the goals left; temperature -> 0 gives the
belief's order.  With a uniform prior only beta / temperature matters (the log-scores are linear
in beta); the temperature is there for callers who fix beta.

Batch API.  ``seen_motion(motion)`` takes a planned ``Motion`` apart into what a participant sees
(the path up to each section cut, the goals, the target); ``simulate_rankings`` ranks a study of
such motions for many participants at once: the evidence once per (motion, section), then per
participant only beta, lapses and noise, in numpy (no Python loop over participants).

Every random draw takes a ``numpy.random.Generator``; the same seed gives the same rankings.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.special import logsumexp

from planners.legibility import normalised_log_prior
from planners.motions import Motion

MODELS: tuple[str, ...] = ("goal_inference", "point_position")
VIEWS: tuple[str, ...] = ("3d", "camera")
DEFAULT_MODEL = "goal_inference"
DEFAULT_VIEW = "3d"
# Degrees: viser's default camera (viser 1.1.1 starts every client's camera with a vertical
# field of view of 75 degrees, as app/viewer/projection.py assumes).
DEFAULT_FOV_Y_DEG = 75.0

# The observer parameters below are *choices*: the paper, and Dragan et al., leave them free.
# Per metre.  Calibrated to the one thing the paper says of its uncluttered block (its
# participants seemed quite sure of the object in both sections): with it, simulated participants
# of the default study put the target first in about 60 % of the uncluttered block's rankings
# after section 1 and 80 % after section 2 (cluttered block: about 25 % and 40 %).  Five times
# planners.legibility.DEFAULT_BETA, which scores trajectories rather than imitating people: with
# Euclidean costs a reach straight at one object of the row explains its neighbour almost as
# well (after section 2 their evidence differs by about 3 cm), so people's certainty needs a
# large beta.
DEFAULT_BETA_MEDIAN = 50.0
# Per normalised image unit (the image's half height): the same belief as DEFAULT_BETA_MEDIAN for
# points as far from the default study's cameras as its objects (on average 0.99 m in front of
# the camera for the cluttered table, 1.03 m for the row, at 75 degrees: an image unit is
# 0.76-0.79 m there), rounded.
DEFAULT_BETA_MEDIAN_CAMERA = 39.0
# Standard deviation of log beta between people: the middle 95 % of betas lie within a factor
# e^(1.96 * 0.5) = 2.7 of the median.
DEFAULT_BETA_SPREAD = 0.5
# Probability that a ranking is uniformly random (inattention, a slip of the mouse).
DEFAULT_LAPSE_RATE = 0.05
# Plackett-Luce temperature: 1 ranks by sampling the observer's belief (probability matching).
DEFAULT_TEMPERATURE = 1.0
# Objects ranked per guess, as the default study.
DEFAULT_RANKING_SIZE = 5
# Metres (in the camera's frame): a point must lie at least this far in front of the camera to be
# projected.
MIN_DEPTH = 1e-6
# Sine of the angle: a camera looking closer than this to straight up or down has no image "up"
# (up = +z).
MIN_VIEW_TILT = 1e-6
# simulate_rankings draws this many participants' rankings at a time (bounded memory: about
# 1024 x 62 rankings x 20 goals x 8 bytes = 10 MB per array for the default study).
PARTICIPANT_CHUNK = 1024
_UP = np.array([0.0, 0.0, 1.0])


# --- input checks -------------------------------------------------------------------------------


def _array(x: Any, name: str) -> np.ndarray:
    try:
        return np.array(x, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a numeric array, got {type(x).__name__}") from exc


def _points(x: Any, name: str) -> np.ndarray:
    """A finite (K, 3) float array, K >= 1.  Shape: -> (K, 3)."""
    arr = _array(x, name)
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise ValueError(f"{name} must have shape (K, 3), got {arr.shape}")
    if arr.shape[0] < 1:
        raise ValueError(f"{name} needs at least one point")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite (no NaN or inf)")
    return arr


def _vector3(x: Any, name: str) -> np.ndarray:
    """A finite (3,) float vector.  Shape: -> (3,)."""
    arr = _array(x, name)
    if arr.shape != (3,):
        raise ValueError(f"{name} must have shape (3,), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite (no NaN or inf)")
    return arr


def _number(x: Any, name: str) -> float:
    if isinstance(x, bool) or not isinstance(x, int | float | np.number):
        raise ValueError(f"{name} must be a number, got {x!r}")
    if not math.isfinite(x):
        raise ValueError(f"{name} must be finite, got {x!r}")
    return float(x)


def _count(x: Any, name: str, *, low: int = 1) -> int:
    if isinstance(x, bool) or not isinstance(x, int | np.integer):
        raise ValueError(f"{name} must be an integer, got {x!r}")
    if x < low:
        raise ValueError(f"{name} must be at least {low}, got {x}")
    return int(x)


def _beta(beta: Any) -> float:
    value = _number(beta, "beta")
    if value < 0:
        raise ValueError(f"beta must be >= 0, got {beta!r}")
    return value


def _temperature(temperature: Any) -> float:
    value = _number(temperature, "temperature")
    if value <= 0:
        raise ValueError(f"temperature must be > 0, got {temperature!r}")
    return value


def _rng(rng: Any) -> np.random.Generator:
    if not isinstance(rng, np.random.Generator):
        raise ValueError(
            f"rng must be a numpy.random.Generator (numpy.random.default_rng(seed)), got {rng!r}"
        )
    return rng


def _choice(value: Any, name: str, valid: tuple[str, ...]) -> str:
    if not isinstance(value, str) or value not in valid:
        raise ValueError(f"unknown {name} {value!r}; valid: {', '.join(valid)}")
    return value


def _readonly(arr: np.ndarray) -> np.ndarray:
    arr = np.array(arr, dtype=float)
    arr.setflags(write=False)
    return arr


# --- the camera ---------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class ObserverCamera:
    """The participant's pinhole camera: at ``position``, looking at ``look_at``, image up = +z.

    ``fov_y_deg`` is the vertical field of view in degrees.  Positions in the frame of the points
    it will project (the caller's choice; see the module docstring).  Shape: position (3,),
    look_at (3,).  Compared by identity (it holds arrays).
    """

    position: np.ndarray
    look_at: np.ndarray
    fov_y_deg: float = DEFAULT_FOV_Y_DEG

    def __post_init__(self) -> None:
        position = _vector3(self.position, "camera position")
        look_at = _vector3(self.look_at, "camera look_at")
        fov = _number(self.fov_y_deg, "fov_y_deg")
        view = look_at - position
        if not np.linalg.norm(view) > 0:
            raise ValueError("camera position and look_at must differ")
        forward = view / np.linalg.norm(view)
        if np.linalg.norm(np.cross(forward, _UP)) < MIN_VIEW_TILT:
            raise ValueError("the camera must not look straight up or down (image up is +z)")
        if not 0 < fov < 180:
            raise ValueError(f"fov_y_deg must lie strictly between 0 and 180, got {fov}")
        object.__setattr__(self, "position", _readonly(position))
        object.__setattr__(self, "look_at", _readonly(look_at))
        object.__setattr__(self, "fov_y_deg", fov)

    def axes(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(right, up, forward): the camera's orthonormal axes.  Shape: 3 x (3,)."""
        view = self.look_at - self.position
        forward = view / np.linalg.norm(view)
        right = np.cross(forward, _UP)
        right /= np.linalg.norm(right)
        return right, np.cross(right, forward), forward


def project_to_image(points: Any, camera: ObserverCamera) -> np.ndarray:
    """Normalised image coordinates of points: centre (0, 0), x right, y up, top edge y = 1.

    A point on the optical axis lands at the centre.  ValueError if a point lies less than
    ``MIN_DEPTH`` in front of the camera.  Shape: points (K, 3) -> (K, 2).
    """
    pts = _points(points, "points")
    if not isinstance(camera, ObserverCamera):
        raise ValueError(f"camera must be an ObserverCamera, got {type(camera).__name__}")
    return _project(pts, camera)


def _project(points: np.ndarray, camera: ObserverCamera) -> np.ndarray:
    """Checked inputs -> image coordinates.  Shape: (K, 3) -> (K, 2)."""
    right, up, forward = camera.axes()
    d = points - camera.position
    depth = d @ forward
    if np.any(depth < MIN_DEPTH):
        raise ValueError("a point lies behind the camera (or on its image plane)")
    scale = 1.0 / (depth * math.tan(math.radians(camera.fov_y_deg) / 2))
    return np.column_stack([(d @ right) * scale, (d @ up) * scale])


# --- evidence and observers' log-scores ---------------------------------------------------------


def _in_view(
    path: np.ndarray, goals: np.ndarray, view: str, camera: ObserverCamera | None
) -> tuple[np.ndarray, np.ndarray]:
    """Path and goals where the view measures them.  Shape: (K, 3), (G, 3) -> (K, D), (G, D)."""
    if view == "3d":
        return path, goals
    if not isinstance(camera, ObserverCamera):
        raise ValueError(f"view='camera' needs an ObserverCamera, got {type(camera).__name__}")
    return _project(path, camera), _project(goals, camera)


def _goal_inference_evidence(path: np.ndarray, goals: np.ndarray) -> np.ndarray:
    """V_G(S) - C(S -> Q) - V_G(Q) per goal.  Shape: (K, D), (G, D) -> (G,)."""
    start, now = path[0], path[-1]
    travelled = float(np.sum(np.linalg.norm(np.diff(path, axis=0), axis=1)))
    v_start = np.linalg.norm(goals - start, axis=1)
    v_now = np.linalg.norm(goals - now, axis=1)
    return v_start - (travelled + v_now)


def _point_position_evidence(path: np.ndarray, goals: np.ndarray) -> np.ndarray:
    """-d(Q, G) from the first two coordinates: x-y on the table (3-D view) or the image's.

    Shape: (K, D), (G, D), D = 2 or 3 -> (G,).
    """
    return -np.linalg.norm(goals[:, :2] - path[-1, :2], axis=1)


def _evidence(
    path: np.ndarray, goals: np.ndarray, model: str, view: str, camera: ObserverCamera | None
) -> np.ndarray:
    """Checked inputs -> evidence.  Shape: (K, 3), (G, 3) -> (G,)."""
    path_v, goals_v = _in_view(path, goals, view, camera)
    if model == "goal_inference":
        return _goal_inference_evidence(path_v, goals_v)
    return _point_position_evidence(path_v, goals_v)


def observer_evidence(
    seen_path: Any,
    goals: Any,
    *,
    model: str = DEFAULT_MODEL,
    view: str = DEFAULT_VIEW,
    camera: ObserverCamera | None = None,
) -> np.ndarray:
    """The observer's exponent per unit beta, E_G (see the module docstring), per goal.

    goal_inference: V_G(S) - C(S -> Q) - V_G(Q) (<= 0: the triangle inequality); point_position:
    -d(Q, G).  ``camera`` is required for ``view="camera"`` and ignored otherwise.
    Shape: seen_path (K, 3) from the start S to the cut Q, K >= 1; goals (G, 3) -> (G,).
    """
    path = _points(seen_path, "seen_path")
    gls = _points(goals, "goals")
    _choice(model, "model", MODELS)
    _choice(view, "view", VIEWS)
    return _evidence(path, gls, model, view, camera)


def goal_log_probabilities(
    seen_path: Any,
    goals: Any,
    *,
    beta: float = DEFAULT_BETA_MEDIAN,
    prior: Any = None,
    view: str = DEFAULT_VIEW,
    camera: ObserverCamera | None = None,
) -> np.ndarray:
    """log P(G | S -> Q) of Dragan et al.'s goal inference, normalised (logsumexp = 0).

    beta per metre (3-D view) or per normalised image unit (camera view); ``prior`` (G,) need not
    be normalised (None: uniform; a goal of prior 0 gets -inf).
    Shape: seen_path (K, 3), K >= 1; goals (G, 3); prior (G,) or None -> (G,).
    """
    path = _points(seen_path, "seen_path")
    gls = _points(goals, "goals")
    b = _beta(beta)
    log_prior = normalised_log_prior(prior, len(gls))
    _choice(view, "view", VIEWS)
    evidence = _evidence(path, gls, "goal_inference", view, camera)
    logits = log_prior + b * evidence
    return logits - logsumexp(logits)


def point_position_log_scores(
    seen_path: Any,
    goals: Any,
    *,
    beta: float = DEFAULT_BETA_MEDIAN,
    view: str = DEFAULT_VIEW,
    camera: ObserverCamera | None = None,
) -> np.ndarray:
    """Normalised log-scores -beta d(Q, G) - logsumexp of the point-position observer.

    Q is the last point of ``seen_path``; d the x-y distance (3-D view) or the image distance
    (camera view).  Shape: seen_path (K, 3), K >= 1; goals (G, 3) -> (G,).
    """
    path = _points(seen_path, "seen_path")
    gls = _points(goals, "goals")
    b = _beta(beta)
    _choice(view, "view", VIEWS)
    logits = b * _evidence(path, gls, "point_position", view, camera)
    return logits - logsumexp(logits)


# --- rankings -----------------------------------------------------------------------------------


def sample_rankings(
    log_scores: Any,
    *,
    size: int = DEFAULT_RANKING_SIZE,
    temperature: float = DEFAULT_TEMPERATURE,
    rng: np.random.Generator,
) -> np.ndarray:
    """Plackett-Luce rankings of each row's goals (Gumbel-top-k), best first, without repeats.

    Row p ranks goal g first with probability softmax(log_scores[p] / temperature)[g], then the
    rest likewise among the goals left.  -inf rules a goal out (it is never ranked); each row
    needs at least ``size`` finite scores.  Shape: log_scores (P, G) -> (P, size) int.
    """
    scores = _array(log_scores, "log_scores")
    if scores.ndim != 2 or scores.shape[1] < 1:
        raise ValueError(f"log_scores must have shape (P, G) with G >= 1, got {scores.shape}")
    if np.any(np.isnan(scores)) or np.any(scores == np.inf):
        raise ValueError("log_scores must not be NaN or +inf (-inf rules a goal out)")
    k = _count(size, "size")
    if k > scores.shape[1]:
        raise ValueError(f"size must be at most the number of goals {scores.shape[1]}, got {k}")
    finite = np.isfinite(scores).sum(axis=1)
    if np.any(finite < k):
        raise ValueError(
            f"every row needs at least size = {k} goals not ruled out (-inf), "
            f"one has {int(finite.min())}"
        )
    tau = _temperature(temperature)
    generator = _rng(rng)
    return _top_k(scores + tau * generator.gumbel(size=scores.shape), k)


def _top_k(keys: np.ndarray, k: int) -> np.ndarray:
    """Indices of the k largest keys along the last axis, largest first.

    Shape: (..., G) -> (..., k).
    """
    if k < keys.shape[-1]:
        part = np.argpartition(-keys, k - 1, axis=-1)[..., :k]
        order = np.argsort(-np.take_along_axis(keys, part, axis=-1), axis=-1)
        return np.take_along_axis(part, order, axis=-1)
    return np.argsort(-keys, axis=-1)


# --- participants -------------------------------------------------------------------------------


@dataclass(frozen=True)
class ObserverParams:
    """How simulated participants observe and rank (all defaults are named *choices* above).

    ``model``: "goal_inference" (default) or "point_position"; ``view``: "3d" or "camera";
    ``beta_median`` (None: ``DEFAULT_BETA_MEDIAN`` in the 3-D view, ``DEFAULT_BETA_MEDIAN_CAMERA``
    in the camera view) and ``beta_spread`` (standard deviation of log beta) of the log-normal
    beta of people; ``lapse_rate``: probability a ranking is uniformly random; ``temperature`` of
    the Plackett-Luce ranking.
    """

    model: str = DEFAULT_MODEL
    view: str = DEFAULT_VIEW
    beta_median: float | None = None
    beta_spread: float = DEFAULT_BETA_SPREAD
    lapse_rate: float = DEFAULT_LAPSE_RATE
    temperature: float = DEFAULT_TEMPERATURE

    def __post_init__(self) -> None:
        _choice(self.model, "model", MODELS)
        _choice(self.view, "view", VIEWS)
        if self.beta_median is None:
            default = DEFAULT_BETA_MEDIAN if self.view == "3d" else DEFAULT_BETA_MEDIAN_CAMERA
            object.__setattr__(self, "beta_median", default)
        median = _number(self.beta_median, "beta_median")
        if median <= 0:
            raise ValueError(f"beta_median must be > 0, got {self.beta_median!r}")
        spread = _number(self.beta_spread, "beta_spread")
        if spread < 0:
            raise ValueError(f"beta_spread must be >= 0, got {self.beta_spread!r}")
        lapse = _number(self.lapse_rate, "lapse_rate")
        if not 0 <= lapse <= 1:
            raise ValueError(f"lapse_rate must lie in [0, 1], got {self.lapse_rate!r}")
        object.__setattr__(self, "beta_median", median)
        object.__setattr__(self, "beta_spread", spread)
        object.__setattr__(self, "lapse_rate", lapse)
        object.__setattr__(self, "temperature", _temperature(self.temperature))


@dataclass(frozen=True, eq=False)
class Participants:
    """Per-person observer parameters: ``beta`` (>= 0) and ``lapse`` probability (in [0, 1]).

    Shape: beta (P,), lapse (P,), P >= 1.  Read-only arrays; compared by identity.
    """

    beta: np.ndarray
    lapse: np.ndarray

    def __post_init__(self) -> None:
        beta = _array(self.beta, "beta")
        lapse = _array(self.lapse, "lapse")
        if beta.ndim != 1 or len(beta) < 1:
            raise ValueError(f"beta must have shape (P,) with P >= 1, got {beta.shape}")
        if lapse.shape != beta.shape:
            raise ValueError(f"lapse must have shape {beta.shape} like beta, got {lapse.shape}")
        if not np.all(np.isfinite(beta)) or np.any(beta < 0):
            raise ValueError("beta must be finite and >= 0")
        if not np.all(np.isfinite(lapse)) or np.any((lapse < 0) | (lapse > 1)):
            raise ValueError("lapse must lie in [0, 1]")
        object.__setattr__(self, "beta", _readonly(beta))
        object.__setattr__(self, "lapse", _readonly(lapse))

    def __len__(self) -> int:
        return len(self.beta)


def draw_participants(n: int, params: ObserverParams, rng: np.random.Generator) -> Participants:
    """``n`` people: log-normal betas (median, spread of ``params``), lapse = ``params.lapse_rate``.

    Shape: -> Participants with beta (n,), lapse (n,).
    """
    count = _count(n, "n")
    if not isinstance(params, ObserverParams):
        raise ValueError(f"params must be ObserverParams, got {type(params).__name__}")
    generator = _rng(rng)
    assert params.beta_median is not None  # set by __post_init__
    beta = params.beta_median * np.exp(params.beta_spread * generator.standard_normal(count))
    return Participants(beta=beta, lapse=np.full(count, params.lapse_rate))


# --- what a participant sees of a motion, and the batch simulation ------------------------------


@dataclass(frozen=True, eq=False)
class SeenMotion:
    """What a participant sees of one motion before each of their rankings.

    ``paths[s]``: the gripper samples from the start up to and including the s-th ranked cut;
    ``goals``: the objects' centres; ``target``: the index (into ``goals``) of the object reached
    for; ``camera``: the participant's camera in the same frame (needed by ``view="camera"``).
    Shape: paths S x (K_s, 3), goals (G, 3).  Read-only arrays; compared by identity.
    """

    paths: tuple[np.ndarray, ...]
    goals: np.ndarray
    target: int
    camera: ObserverCamera | None = None

    def __post_init__(self) -> None:
        paths = tuple(self.paths)
        if not paths:
            raise ValueError("a seen motion needs at least one seen path")
        checked = tuple(_readonly(_points(p, f"paths[{i}]")) for i, p in enumerate(paths))
        goals = _readonly(_points(self.goals, "goals"))
        if isinstance(self.target, bool) or not isinstance(self.target, int | np.integer):
            raise ValueError(f"target must be an integer goal index, got {self.target!r}")
        if not 0 <= self.target < len(goals):
            raise ValueError(f"target must lie in 0..{len(goals) - 1}, got {self.target}")
        if self.camera is not None and not isinstance(self.camera, ObserverCamera):
            raise ValueError(
                f"camera must be an ObserverCamera or None, got {type(self.camera).__name__}"
            )
        object.__setattr__(self, "paths", checked)
        object.__setattr__(self, "goals", goals)
        object.__setattr__(self, "target", int(self.target))


def seen_motion(
    motion: Motion,
    *,
    after_sections: Sequence[int] | None = None,
    camera: ObserverCamera | None = None,
) -> SeenMotion:
    """What a participant sees of ``motion`` before ranking after each of ``after_sections``.

    The path after section k is ``trajectory.p_base_gripper`` from the start to the end of section
    k (its cut sample included); ``after_sections`` defaults to every section but the last (the
    default study: 1 and 2).  Goals are ``request.layout.positions``, the target the index of
    ``request.target_id`` among them; all in the base frame, so ``camera`` must be too.
    Shape: -> SeenMotion with paths S x (K_s, 3), goals (G, 3).
    """
    if not isinstance(motion, Motion):
        raise ValueError(f"motion must be a planners.Motion, got {type(motion).__name__}")
    trajectory = motion.trajectory
    if after_sections is None:
        sections: list[int] = list(range(1, trajectory.n_sections))
    else:
        sections = list(after_sections)
    if not sections:
        raise ValueError("after_sections must name at least one section (a one-section motion?)")
    paths = []
    for k in sections:
        _, stop = trajectory.section_slice(k)  # ValueError naming the valid sections
        paths.append(trajectory.p_base_gripper[: stop + 1])
    layout = motion.request.layout
    return SeenMotion(
        paths=tuple(paths),
        goals=layout.positions,
        target=layout.ids.index(motion.request.target_id),
        camera=camera,
    )


def _evidence_table(
    seen: Sequence[SeenMotion], params: ObserverParams
) -> tuple[np.ndarray, np.ndarray]:
    """Evidence per (motion, section, goal), 0 where a motion has fewer goals, and the mask of
    real goals.  Shape: -> (M, S, G_max) float, (M, G_max) bool.
    """
    n_goals = max(len(m.goals) for m in seen)
    n_sections = len(seen[0].paths)
    table = np.zeros((len(seen), n_sections, n_goals))
    valid = np.zeros((len(seen), n_goals), dtype=bool)
    for i, m in enumerate(seen):
        if params.view == "camera" and m.camera is None:
            raise ValueError(f"view='camera' needs a camera, seen motion {i} has none")
        valid[i, : len(m.goals)] = True
        for s, path in enumerate(m.paths):
            table[i, s, : len(m.goals)] = _evidence(
                path, m.goals, params.model, params.view, m.camera
            )
    return table, valid


def simulate_rankings(
    seen: Sequence[SeenMotion],
    params: ObserverParams,
    participants: int | Participants,
    rng: np.random.Generator,
    *,
    size: int = DEFAULT_RANKING_SIZE,
) -> np.ndarray:
    """Every participant's ranking after every ranked section of every motion.

    ``participants``: a number of people to draw (``draw_participants``) or drawn ones.  The
    evidence is computed once per (motion, section); per participant only beta, the lapses (each
    ranking independently, with the person's lapse probability: then uniform over the motion's
    goals) and the Plackett-Luce noise at ``params.temperature``.  Goal indices refer to each
    motion's own ``goals``; every motion needs as many seen paths and at least ``size`` goals.
    Shape: seen M x SeenMotion (S paths each) -> (P, M, S, size) int.
    """
    motions = list(seen)
    if not motions:
        raise ValueError("seen must hold at least one SeenMotion")
    if not all(isinstance(m, SeenMotion) for m in motions):
        raise ValueError("seen must hold SeenMotion instances (see seen_motion)")
    n_sections = {len(m.paths) for m in motions}
    if len(n_sections) != 1:
        raise ValueError(
            f"every motion needs the same number of seen paths, got {sorted(n_sections)}"
        )
    if not isinstance(params, ObserverParams):
        raise ValueError(f"params must be ObserverParams, got {type(params).__name__}")
    k = _count(size, "size")
    fewest = min(len(m.goals) for m in motions)
    if k > fewest:
        raise ValueError(f"size must be at most the fewest goals of a motion, {fewest}, got {k}")
    generator = _rng(rng)
    if isinstance(participants, Participants):
        people = participants
    elif isinstance(participants, int | np.integer) and not isinstance(participants, bool):
        people = draw_participants(int(participants), params, generator)
    else:
        raise ValueError(
            f"participants must be a count or Participants, got {type(participants).__name__}"
        )

    evidence, valid = _evidence_table(motions, params)
    ruled_out = ~valid[:, None, :]  # (M, 1, G): padding beyond a motion's goals
    out = np.empty((len(people), len(motions), evidence.shape[1], k), dtype=np.int64)
    for lo in range(0, len(people), PARTICIPANT_CHUNK):
        hi = min(lo + PARTICIPANT_CHUNK, len(people))
        beta = people.beta[lo:hi, None, None, None]
        lapse = people.lapse[lo:hi, None, None]
        lapsed = generator.random((hi - lo, *evidence.shape[:2])) < lapse  # (p, M, S)
        keys = generator.gumbel(size=(hi - lo, *evidence.shape))
        keys *= params.temperature
        # A lapsed ranking ranks by the noise alone: uniform over the motion's goals.
        keys += np.where(lapsed[..., None], 0.0, beta * evidence)
        keys[:, np.broadcast_to(ruled_out, evidence.shape)] = -np.inf
        out[lo:hi] = _top_k(keys, k)
    return out


def top1_correct(rankings: Any, seen: Sequence[SeenMotion]) -> np.ndarray:
    """Whether each ranking put the motion's target first.

    Shape: rankings (P, M, S, size), seen M x SeenMotion -> (P, M, S) bool.
    """
    motions = list(seen)
    if not all(isinstance(m, SeenMotion) for m in motions):
        raise ValueError("seen must hold SeenMotion instances (see seen_motion)")
    ranks = np.asarray(rankings)
    if ranks.ndim != 4 or ranks.shape[1] != len(motions) or ranks.shape[3] < 1:
        raise ValueError(
            f"rankings must have shape (P, {len(motions)}, S, size) for {len(motions)} motions, "
            f"got {ranks.shape}"
        )
    targets = np.array([m.target for m in motions])
    return np.asarray(ranks[..., 0] == targets[None, :, None])


__all__ = [
    "DEFAULT_BETA_MEDIAN",
    "DEFAULT_BETA_MEDIAN_CAMERA",
    "DEFAULT_BETA_SPREAD",
    "DEFAULT_FOV_Y_DEG",
    "DEFAULT_LAPSE_RATE",
    "DEFAULT_MODEL",
    "DEFAULT_RANKING_SIZE",
    "DEFAULT_TEMPERATURE",
    "DEFAULT_VIEW",
    "MODELS",
    "VIEWS",
    "ObserverCamera",
    "ObserverParams",
    "Participants",
    "SeenMotion",
    "draw_participants",
    "goal_log_probabilities",
    "observer_evidence",
    "point_position_log_scores",
    "project_to_image",
    "sample_rankings",
    "seen_motion",
    "simulate_rankings",
    "top1_correct",
]
