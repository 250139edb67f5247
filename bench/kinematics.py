"""Kinematics throughput: FK calls per second, IK waypoints per second along the five straight
reaches of the uncluttered row, and trajectory build time per reach.

Run from the repository root:  .venv/bin/python -m bench.kinematics
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

from planners.baxter import Q_HOME_RIGHT, load_baxter
from planners.layouts import load_layout
from planners.straight import plan_straight_line
from planners.trajectory import build_trajectory, sample_path

N_FK = 20_000
N_WAYPOINTS = 100  # Cartesian waypoints of each straight reach
REPEATS = 5  # best-of, to damp noise from other processes


def best_time(fn: Callable[[], object], repeats: int = REPEATS) -> float:
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - start)
    return best


def main() -> None:
    start = time.perf_counter()
    robot = load_baxter()
    print(f"load_baxter: {(time.perf_counter() - start) * 1000:.0f} ms")

    rng = np.random.default_rng(0)
    q_random = rng.uniform(robot.lower, robot.upper, size=(N_FK, 7))

    def fk_loop() -> None:
        for q in q_random:
            robot.fk(q)

    seconds = best_time(fk_loop, repeats=3)
    print(f"fk: {N_FK / seconds:,.0f} calls/s ({seconds / N_FK * 1e6:.1f} us each)")

    T_home = robot.fk(Q_HOME_RIGHT)
    p_home, R_home = T_home[:3, 3], T_home[:3, :3]
    layout = load_layout("uncluttered-row")
    print(f"\nstraight reaches from home {np.round(p_home, 3).tolist()}, {N_WAYPOINTS} waypoints")
    header = "object  length_m  duration_s  samples  ik_waypoints/s  build_ms  joint_poses/s"
    print(header)
    total_samples, total_ik = 0, 0.0
    for obj in layout.objects:
        path = plan_straight_line(p_home, obj.position, N_WAYPOINTS)
        _, p_samples, _ = sample_path(path)
        ik_s = best_time(lambda p=p_samples: robot.ik_path(p, R_home, Q_HOME_RIGHT))
        build_s = best_time(
            lambda path=path: build_trajectory(
                path, baxter=robot, q_start=Q_HOME_RIGHT, R_base_gripper=R_home
            )
        )
        traj = build_trajectory(path, baxter=robot, q_start=Q_HOME_RIGHT, R_base_gripper=R_home)
        poses_s = best_time(lambda q=traj.q: robot.local_joint_poses(q))
        length = float(np.linalg.norm(obj.position - p_home))
        total_samples += traj.n_samples
        total_ik += ik_s
        print(
            f"{obj.label:>6}  {length:8.3f}  {traj.duration:10.2f}  {traj.n_samples:7d}  "
            f"{traj.n_samples / ik_s:14,.0f}  {build_s * 1000:8.1f}  "
            f"{traj.n_samples / poses_s:13,.0f}"
        )
    print(f"all reaches: {total_samples / total_ik:,.0f} IK waypoints/s")


if __name__ == "__main__":
    main()
