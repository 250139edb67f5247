"""Motion planning and kinematics for legible-motion studies (no dependency on the web app).

Public API:

- ``clutteredness(xy, *, variant="paper", unit="m")``: xi of a layout ("paper", "textbook",
  "spread", "scale_free"; ``CLUTTER_UNITS`` names each value's unit: the paper's is m²).
- ``plan_potential_field(start, target, obstacles, *, xi, **params)``: entropy-scaled potential
  field with the height-only-decreases smoother. Shape: -> (T, 3).
- ``plan_bodden(start, target, objects, *, heuristic="point_position", **params)``: the legible
  trajectory optimiser of Bodden et al. (15 keyframes, SLSQP). Shape: -> (N, 3).
- ``plan_straight_line(start, target, n)``: the baseline. Shape: -> (n, 3).
- ``PLANNERS`` (name -> planner) and ``planner_name(name)``: the name pages and figures show
  (``PLANNER_NAMES``: "Potential field (entropy-scaled)", "Bodden et al.", "Straight line").
- ``legibility(trajectory, goals, target, ...)`` (Dragan et al., f(t) = T - t) and the
  point-position observer ``point_position_ranking`` / ``observer_rankings``.
- Simulated participants (``planners.observers``): Dragan et al.'s goal inference (the default
  observer) or the point-position heuristic, in 3-D or through the participant's camera
  (``ObserverCamera``, ``project_to_image``), ``observer_evidence``, ``goal_log_probabilities``,
  ``point_position_log_scores``; people with their own beta and lapses (``ObserverParams``,
  ``draw_participants`` -> ``Participants``), Plackett-Luce rankings (``sample_rankings``,
  Shape: (P, G) -> (P, size)), and a study at once: ``seen_motion(motion)`` -> ``SeenMotion``,
  ``simulate_rankings(seen, params, n, rng)`` (Shape: -> (P, M, S, size)), ``top1_correct``.
- Layouts as data files (``load_layout``), Baxter kinematics (``load_baxter``), timed joint
  trajectories with section cuts (``build_trajectory``), and every motion of a study planned
  once and cached on disk (``study_motions``).
- ``check_motion(path, layout, target_id, ...)``: is a motion valid (the gripper sphere clears
  every other object, the path ends at the target, the field converged); ``check_motions``
  runs it over planned motions.

All positions are in the Baxter base frame (metres) unless a name says otherwise.
``planners.meshes`` (viewer meshes) is heavier and is imported on its own.
"""

from planners.baxter import (
    BASE_HEIGHT_IN_WORLD,
    GRIPPER_FRAME,
    OBJECT_SIZE,
    Q_HOME_RIGHT,
    Q_REST_LEFT,
    RIGHT_ARM_JOINTS,
    TABLE,
    Baxter,
    IKError,
    Table,
    load_baxter,
)
from planners.bodden import HEURISTICS, BoddenParams, bodden_objective, plan_bodden
from planners.clutter import CLUTTER_UNITS, CLUTTER_VARIANTS, LENGTH_UNITS, clutteredness
from planners.layouts import Layout, SceneObject, available_layouts, load_layout
from planners.legibility import (
    goal_probabilities,
    legibility,
    observer_rankings,
    point_position_ranking,
)
from planners.motions import (
    PLANNER_NAMES,
    PLANNERS,
    Motion,
    MotionRequest,
    Timing,
    check_motions,
    keep_in_workspace,
    planner_name,
    study_motions,
)
from planners.observers import (
    ObserverCamera,
    ObserverParams,
    Participants,
    SeenMotion,
    draw_participants,
    goal_log_probabilities,
    observer_evidence,
    point_position_log_scores,
    project_to_image,
    sample_rankings,
    seen_motion,
    simulate_rankings,
    top1_correct,
)
from planners.potential_field import (
    PotentialFieldError,
    PotentialFieldParams,
    PotentialFieldResult,
    plan_potential_field,
    plan_potential_field_result,
)
from planners.straight import plan_straight_line
from planners.trajectory import SectionCut, Trajectory, build_trajectory, sample_path
from planners.validity import (
    GRIPPER_CLEARANCE_RADIUS,
    MotionValidity,
    check_motion,
    format_failures,
)

__all__ = [
    "BASE_HEIGHT_IN_WORLD",
    "CLUTTER_UNITS",
    "CLUTTER_VARIANTS",
    "GRIPPER_CLEARANCE_RADIUS",
    "GRIPPER_FRAME",
    "HEURISTICS",
    "OBJECT_SIZE",
    "PLANNERS",
    "PLANNER_NAMES",
    "Q_HOME_RIGHT",
    "Q_REST_LEFT",
    "RIGHT_ARM_JOINTS",
    "TABLE",
    "Baxter",
    "BoddenParams",
    "IKError",
    "LENGTH_UNITS",
    "Layout",
    "Motion",
    "MotionRequest",
    "MotionValidity",
    "ObserverCamera",
    "ObserverParams",
    "Participants",
    "PotentialFieldError",
    "PotentialFieldParams",
    "PotentialFieldResult",
    "SceneObject",
    "SectionCut",
    "SeenMotion",
    "Table",
    "Timing",
    "Trajectory",
    "available_layouts",
    "bodden_objective",
    "build_trajectory",
    "check_motion",
    "check_motions",
    "clutteredness",
    "draw_participants",
    "format_failures",
    "goal_log_probabilities",
    "goal_probabilities",
    "keep_in_workspace",
    "legibility",
    "load_baxter",
    "load_layout",
    "observer_evidence",
    "observer_rankings",
    "plan_bodden",
    "plan_potential_field",
    "plan_potential_field_result",
    "plan_straight_line",
    "planner_name",
    "point_position_log_scores",
    "point_position_ranking",
    "project_to_image",
    "sample_path",
    "sample_rankings",
    "seen_motion",
    "simulate_rankings",
    "study_motions",
    "top1_correct",
]
