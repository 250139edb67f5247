"""Motion planning and kinematics for the legible-motion study.

Modules: ``baxter`` (FK/IK of Baxter's right gripper, scene constants), ``layouts`` (object
layouts from JSON data files), ``straight`` (straight-line paths), ``trajectory`` (timing, IK and
section cuts).  ``planners.meshes`` (viewer meshes) is heavier and is imported on its own.
All positions are in the Baxter base frame unless a name says otherwise.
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
from planners.layouts import Layout, SceneObject, available_layouts, load_layout
from planners.straight import plan_straight_line
from planners.trajectory import SectionCut, Trajectory, build_trajectory, sample_path

__all__ = [
    "BASE_HEIGHT_IN_WORLD",
    "GRIPPER_FRAME",
    "OBJECT_SIZE",
    "Q_HOME_RIGHT",
    "Q_REST_LEFT",
    "RIGHT_ARM_JOINTS",
    "TABLE",
    "Baxter",
    "IKError",
    "Layout",
    "SceneObject",
    "SectionCut",
    "Table",
    "Trajectory",
    "available_layouts",
    "build_trajectory",
    "load_baxter",
    "load_layout",
    "plan_straight_line",
    "sample_path",
]
