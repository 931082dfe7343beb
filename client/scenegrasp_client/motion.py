"""Executing a planned grasp on a robot through a motion adapter.

A ``MotionAdapter`` is the four things a grasp needs from an arm with a parallel gripper, in the
world frame the planner answered in (the TCP frame of docs/conventions.md: z approach, y closing axis):

    open_gripper(width)      open the jaws to ``width`` m
    move_to(tcp_pose)        move the TCP in a straight line to a (4, 4) pose; False if it cannot
    close_gripper()          close until contact; True if something is held
    move_home()              back to a safe start pose

``execute_grasp`` runs the paper's sequence: open, pre-grasp STANDOFF behind the grasp along the
approach, approach, close, lift LIFT straight up, home. ``execute_first_feasible`` tries the
planner's ranked grasps until one can be approached (the paper executes the first kinematically
feasible grasp), skipping those the network rates below MIN_QUALITY: in the benchmark, STG and
SAG grasps rated under 0.5 held in 3 of 22 single-object trials and 0 of 92 clutter attempts
(those rated 0.5 or more: 241 of 263 and 100 of 113), so a robot is better off asking again.
Adapters: ``adapters.franky`` (a real Panda through franky), and the simulated
world's adapter in the server package (``scenegrasp.sim.adapter``) for tests.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, Sequence

import numpy as np

from scenegrasp_client.franka import LIFT, MAX_OPENING, STANDOFF

MIN_QUALITY = 0.5  # the grasp network's success probability below which a grasp is not tried (its label threshold)


class MotionAdapter(Protocol):
    def open_gripper(self, width: float) -> None: ...

    def move_to(self, tcp_pose: np.ndarray) -> bool: ...

    def close_gripper(self) -> bool: ...

    def move_home(self) -> None: ...


@dataclass
class ExecutionResult:
    """held: the gripper holds something after the lift; stage: where it stopped
    ("done", "pre-grasp", "approach", "close", "lift", or "quality": no grasp rated high enough)."""

    held: bool
    stage: str
    grasp_index: int = 0


def pre_grasp(tcp_pose: np.ndarray, standoff: float = STANDOFF) -> np.ndarray:
    pose = np.array(tcp_pose, float)
    pose[:3, 3] -= standoff * pose[:3, 2]
    return pose


def execute_grasp(adapter: MotionAdapter, grasp, standoff: float = STANDOFF, lift: float = LIFT) -> ExecutionResult:
    """Run one grasp (anything with ``pose`` (4, 4) and ``width``) through ``adapter``."""
    pose = np.asarray(grasp.pose, float)
    adapter.open_gripper(MAX_OPENING)
    if not adapter.move_to(pre_grasp(pose, standoff)):
        return ExecutionResult(False, "pre-grasp")
    if not adapter.move_to(pose):
        adapter.move_home()
        return ExecutionResult(False, "approach")
    if not adapter.close_gripper():
        adapter.move_to(pre_grasp(pose, standoff))
        adapter.move_home()
        return ExecutionResult(False, "close")
    lifted = pose.copy()
    lifted[2, 3] += lift
    if not adapter.move_to(lifted):
        return ExecutionResult(False, "lift")
    held = adapter.close_gripper()
    adapter.move_home()
    return ExecutionResult(held, "done" if held else "lift")


def execute_first_feasible(adapter: MotionAdapter, grasps: Sequence, standoff: float = STANDOFF,
                           lift: float = LIFT, min_quality: float = MIN_QUALITY) -> ExecutionResult:
    """Try ``grasps`` (each with ``pose``, ``width`` and ``quality``) best first; skip those rated
    below ``min_quality`` (0 tries every one) and those whose pre-grasp pose cannot be reached."""
    tried = False
    for k, grasp in enumerate(grasps):
        if grasp.quality < min_quality:
            continue
        tried = True
        result = execute_grasp(adapter, grasp, standoff, lift)
        if result.stage != "pre-grasp":
            result.grasp_index = k
            return result
    return ExecutionResult(False, "pre-grasp" if tried else "quality", -1)
