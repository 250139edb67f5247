"""What a power simulation can be asked: its observers, sample sizes and runs, and their limits.

``python -m app power``, the dashboard's Pilot page and ``python -m app simulate`` (the same
observers, walking the HTTP API one participant at a time) offer these.
"""

from __future__ import annotations

from planners import ObserverParams

# The observers by name, as `python -m app power` and the dashboard's Pilot page offer them.
OBSERVER_PARAMS: dict[str, ObserverParams] = {
    "goal_inference": ObserverParams(),
    "goal_inference_camera": ObserverParams(view="camera"),
    "point_position": ObserverParams(model="point_position"),
    "point_position_camera": ObserverParams(model="point_position", view="camera"),
    "random": ObserverParams(lapse_rate=1.0),  # every ranking a uniform guess: no effect
}
# goal_inference is power's default: the point-position heuristic is what Bodden's planner
# optimises, so it would favour that planner by construction.
DEFAULT_MODEL_OBSERVER = "goal_inference"
# The observers a power simulation can assume (planners.observers; defaults are named choices
# there), the same as `python -m app simulate`'s.
OBSERVERS: dict[str, ObserverParams] = OBSERVER_PARAMS
DEFAULT_OBSERVER = DEFAULT_MODEL_OBSERVER
DEFAULT_NS: tuple[int, ...] = (10, 20, 40, 80)
DEFAULT_RUNS = 200
MAX_RUNS = 10_000
MAX_N = 2_000
