"""Observer models for scoring trajectories without people.

Goal inference after Dragan et al. (HRI 2013): an observer who has seen the motion from the start
S to the current point Q believes in goal G with

    P(G | x_{S->Q})  proportional to  P(G) * exp(beta * (V_G(S) - V_G(Q))),

where V_G is the Euclidean distance to G (the cost of the path already travelled is the same for
every goal and cancels).  Legibility of a whole trajectory is the time-weighted mean belief in the
true goal, integral P(G* | ...) f(t) dt / integral f(t) dt with f(t) = T - t, so early clarity
counts most.

Point-position observer (the heuristic of Bodden et al. used by the study): at any moment the
guess is the object nearest to the end effector in x-y; ranking all objects by that distance
gives a deterministic stand-in for a participant's rank list at a section cut.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from scipy.special import logsumexp

# Per metre: a goal whose distance dropped 0.1 m more than another's gets e^1 ~ 2.7x the odds
# (objects in the study are 0.1-0.2 m apart).  *choice*: Dragan et al. leave beta free.
DEFAULT_BETA = 10.0
# Metres: x-y distances closer than this count as a tie (then the lower goal index ranks first);
# without it, round-off would break ties between mirror-image goals at random.
TIE_TOLERANCE = 1e-9
# How observer_rankings reads a fraction: of the waypoint index (as the published study code
# cuts sections) or of the arc length.
FRACTION_MODES: tuple[str, ...] = ("index", "arc_length")


def _points(x: Any, name: str, *, dims: tuple[int, ...] = (3,), min_rows: int = 1) -> np.ndarray:
    """A finite (K, D) float array, D in ``dims``.  Shape: -> (K, D)."""
    try:
        arr = np.asarray(x, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a numeric array, got {type(x).__name__}") from exc
    want = " or ".join(f"(K, {d})" for d in dims)
    if arr.ndim != 2 or arr.shape[1] not in dims:
        raise ValueError(f"{name} must have shape {want}, got {arr.shape}")
    if arr.shape[0] < min_rows:
        raise ValueError(f"{name} needs at least {min_rows} rows, got {arr.shape[0]}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite (no NaN or inf)")
    return arr


def _point(x: Any, name: str, *, dims: tuple[int, ...] = (3,)) -> np.ndarray:
    """A finite (D,) float vector, D in ``dims``.  Shape: -> (D,)."""
    try:
        arr = np.asarray(x, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a numeric vector, got {type(x).__name__}") from exc
    if arr.ndim != 1 or arr.shape[0] not in dims:
        want = " or ".join(f"({d},)" for d in dims)
        raise ValueError(f"{name} must have shape {want}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite (no NaN or inf)")
    return arr


def _beta(beta: Any) -> float:
    if isinstance(beta, bool) or not isinstance(beta, int | float | np.number):
        raise ValueError(f"beta must be a number (per metre), got {beta!r}")
    if not math.isfinite(beta) or beta < 0:
        raise ValueError(f"beta must be finite and >= 0 (per metre), got {beta!r}")
    return float(beta)


def normalised_log_prior(prior: Any, n_goals: int) -> np.ndarray:
    """Normalised log prior; -inf for goals of prior 0.  Shape: -> (G,)."""
    if prior is None:
        return np.full(n_goals, -math.log(n_goals))
    try:
        p = np.asarray(prior, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"prior must be a numeric vector, got {type(prior).__name__}") from exc
    if p.shape != (n_goals,):
        raise ValueError(f"prior must have shape ({n_goals},), one weight per goal, got {p.shape}")
    if not np.all(np.isfinite(p)):
        raise ValueError("prior must be finite (no NaN or inf)")
    if np.any(p < 0):
        raise ValueError("prior weights must be >= 0")
    total = float(p.sum())
    if total <= 0:
        raise ValueError("prior must have a positive weight somewhere")
    with np.errstate(divide="ignore"):  # log(0) = -inf is meant: such a goal is ruled out
        return np.log(p / total)


def _target(target: Any, n_goals: int) -> int:
    if isinstance(target, bool) or not isinstance(target, int | np.integer):
        raise ValueError(f"target must be an integer goal index, got {target!r}")
    if not 0 <= target < n_goals:
        raise ValueError(f"target must lie in 0..{n_goals - 1}, got {target}")
    return int(target)


def _goal_log_probabilities(
    points: np.ndarray, goals: np.ndarray, start: np.ndarray, beta: float, log_prior: np.ndarray
) -> np.ndarray:
    """Checked inputs -> log P(G | x_{S->Q}).  Shape: (T, 3), (G, 3), (3,) -> (T, G)."""
    v_start = np.linalg.norm(goals - start, axis=1)  # (G,)
    v_now = np.linalg.norm(points[:, None, :] - goals[None, :, :], axis=2)  # (T, G)
    logits = log_prior + beta * (v_start - v_now)
    # log-sum-exp: large beta * distance must not overflow exp.
    return logits - logsumexp(logits, axis=1, keepdims=True)


def goal_probabilities(
    points: Any,
    goals: Any,
    start: Any,
    *,
    beta: float = DEFAULT_BETA,
    prior: Any = None,
) -> np.ndarray:
    """Dragan et al.'s belief in each goal after seeing the motion from ``start`` to each point.

    Shape: points (T, 3), goals (G, 3), start (3,), prior (G,) or None (uniform) -> (T, G),
    each row summing to 1.  ``beta`` is per metre; ``prior`` need not be normalised.
    """
    pts = _points(points, "points")
    gls = _points(goals, "goals")
    s = _point(start, "start")
    b = _beta(beta)
    log_prior = normalised_log_prior(prior, len(gls))
    return np.exp(_goal_log_probabilities(pts, gls, s, b, log_prior))


def _trapezoid(y: np.ndarray, t: np.ndarray) -> float:
    return float(np.sum(0.5 * (y[1:] + y[:-1]) * np.diff(t)))


def legibility(
    trajectory: Any,
    goals: Any,
    target: int,
    *,
    times: Any = None,
    beta: float = DEFAULT_BETA,
    prior: Any = None,
) -> float:
    """Legibility of ``trajectory`` for goal ``target`` (Dragan et al. 2013), in [0, 1].

    integral P(G* | x_{S->x(t)}) f(t) dt / integral f(t) dt, f(t) = t_end - t, trapezoid rule;
    S = trajectory[0].  Shape: trajectory (T, 3), T >= 2; goals (G, 3); times (T,) strictly
    increasing (default: uniform samples); prior (G,) or None.  ``beta`` is per metre.
    """
    path = _points(trajectory, "trajectory", min_rows=2)
    gls = _points(goals, "goals")
    goal = _target(target, len(gls))
    if times is None:
        t = np.linspace(0.0, 1.0, len(path))
    else:
        try:
            t = np.asarray(times, dtype=float)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"times must be a numeric vector, got {type(times).__name__}") from exc
        if t.shape != (len(path),):
            raise ValueError(f"times must have shape ({len(path)},), one per sample, got {t.shape}")
        if not np.all(np.isfinite(t)):
            raise ValueError("times must be finite (no NaN or inf)")
        if not np.all(np.diff(t) > 0):
            raise ValueError("times must be strictly increasing")
    b = _beta(beta)
    log_prior = normalised_log_prior(prior, len(gls))

    belief = np.exp(_goal_log_probabilities(path, gls, path[0], b, log_prior)[:, goal])
    weight = t[-1] - t
    value = _trapezoid(belief * weight, t) / _trapezoid(weight, t)
    return min(1.0, max(0.0, value))  # round-off only


def point_position_ranking(point: Any, goals: Any) -> np.ndarray:
    """Goal indices ranked by x-y distance from ``point``, nearest first.

    Distances within ``TIE_TOLERANCE`` of the first of a run count as equal; ties go to the lower
    index.  Shape: point (2,) or (3,), goals (G, 2) or (G, 3) -> (G,) int.
    """
    p = _point(point, "point", dims=(2, 3))
    gls = _points(goals, "goals", dims=(2, 3))
    return _ranking(p[:2], gls[:, :2])


def _ranking(p_xy: np.ndarray, goals_xy: np.ndarray) -> np.ndarray:
    """Checked inputs -> ranking.  Shape: (2,), (G, 2) -> (G,) int."""
    distance = np.hypot(*(goals_xy - p_xy).T)
    order = np.argsort(distance, kind="stable")
    ranked: list[int] = []
    run: list[int] = []
    for index in order:
        if run and distance[index] - distance[run[0]] > TIE_TOLERANCE:
            ranked.extend(sorted(run))
            run = []
        run.append(int(index))
    ranked.extend(sorted(run))
    return np.array(ranked, dtype=int)


def observer_rankings(
    trajectory: Any, goals: Any, at_fractions: Any, *, by: str = "index"
) -> list[np.ndarray]:
    """Point-position rankings of the goals at fractions of the trajectory (e.g. section cuts).

    ``by="index"``: the waypoint at index round(f * (T - 1)), halves rounded up (as the study's
    section cuts).  ``by="arc_length"``: the point at fraction f of the path length (linear
    between waypoints).  Shape: trajectory (T, 3), goals (G, 2) or (G, 3), at_fractions (K,) in
    [0, 1] -> K arrays of shape (G,).
    """
    path = _points(trajectory, "trajectory")
    gls = _points(goals, "goals", dims=(2, 3))
    try:
        fractions = np.asarray(at_fractions, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(
            f"at_fractions must be a numeric vector, got {type(at_fractions).__name__}"
        ) from exc
    if fractions.ndim != 1:
        raise ValueError(f"at_fractions must have shape (K,), got {fractions.shape}")
    if not np.all(np.isfinite(fractions)) or np.any((fractions < 0) | (fractions > 1)):
        raise ValueError(f"at_fractions must lie in [0, 1], got {fractions.tolist()}")
    if not isinstance(by, str) or by not in FRACTION_MODES:
        raise ValueError(f"unknown fraction mode {by!r}; valid: {', '.join(FRACTION_MODES)}")

    if by == "index":
        indices = np.floor(fractions * (len(path) - 1) + 0.5).astype(int)
        at = path[indices]
    else:
        s_way = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))])
        if s_way[-1] == 0:  # the end effector never moves: every fraction is the start
            at = np.repeat(path[:1], len(fractions), axis=0)
        else:
            # Repeated waypoints would give np.interp a flat x-range.
            keep = np.concatenate([[True], np.diff(s_way) > 0])
            s = fractions * s_way[-1]
            at = np.column_stack([np.interp(s, s_way[keep], path[keep, i]) for i in range(3)])
    return [_ranking(q[:2], gls[:, :2]) for q in at]


__all__ = [
    "DEFAULT_BETA",
    "FRACTION_MODES",
    "TIE_TOLERANCE",
    "goal_probabilities",
    "legibility",
    "observer_rankings",
    "point_position_ranking",
]
