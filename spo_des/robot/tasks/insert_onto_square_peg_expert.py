"""The InsertOntoSquarePeg expert's decision: where the gripper goes next, read off the state.

Pure and batched like StackBlocks' expert: each row's phase (ring loose, held, around
the peg) comes from that row alone, every phase is computed for all rows and the
applicable one is selected per row.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from spo_des.models.protocols import BoolArray, FloatArray
from spo_des.robot import panda
from spo_des.robot.geometry import wrap_quarter_turn, yaw_of

if TYPE_CHECKING:
    from spo_des.robot.tasks.insert_onto_square_peg import InsertOntoSquarePeg

Views = dict[str, FloatArray]
Targets = tuple[FloatArray, FloatArray, FloatArray]


@dataclass(frozen=True)
class Scene:
    """What every phase reads, computed once per call."""

    ee: FloatArray
    ring: FloatArray
    peg: FloatArray
    ee_yaw: FloatArray
    ring_yaw: FloatArray
    peg_yaw: FloatArray
    gap: FloatArray
    closed: BoolArray

    @classmethod
    def of(cls, task: InsertOntoSquarePeg, v: Views) -> Scene:
        """Read the scene off the state views."""
        return cls(
            ee=v["ee_pose"][:, :3],
            ring=v["ring.pose"][:, :3],
            peg=v["target_peg.pose"][:, :3],
            ee_yaw=yaw_of(v["ee_pose"][:, 3:]),
            ring_yaw=yaw_of(v["ring.pose"][:, 3:]),
            peg_yaw=yaw_of(v["target_peg.pose"][:, 3:]),
            gap=v["fingers"].sum(axis=1) - task.finger_gap_offset_m,
            closed=v["gripper_cmd"][:, 0] < 0,
        )


def expert_targets(task: InsertOntoSquarePeg, v: Views) -> Targets:
    """Target gripper position ``[N, 3]``, heading ``[N]`` and gripper command ``[N]``."""
    sc = Scene.of(task, v)
    held = task.held(v)
    done = task.inserted(v)
    pos, yaw, grip = _pick(task, sc)
    for mask, (p, y, g) in ((held, _insert(task, sc, v)), (done, _retreat(task, sc))):
        pos = np.where(mask[:, None], p, pos)
        yaw = np.where(mask, y, yaw)
        grip = np.where(mask, g, grip)
    return pos, yaw, grip


def _pick(task: InsertOntoSquarePeg, sc: Scene) -> Targets:
    """Ring loose: hover over it, open, line up, descend, close across its outside."""
    turn = wrap_quarter_turn(sc.ring_yaw - sc.ee_yaw)
    xy_err = np.linalg.norm(sc.ring[:, :2] - sc.ee[:, :2], axis=1)
    hover = sc.ring + np.array([0.0, 0.0, task.hover_m])
    aligned = (xy_err < task.grasp_align_tol_m) & (np.abs(turn) < task.grasp_yaw_tol_rad)
    opened = sc.gap > 2 * task.ring_outer_half_m + task.release_gap_m
    closing = sc.closed & (xy_err < 2 * task.grasp_align_tol_m)
    level = np.abs(sc.ee[:, 2] - sc.ring[:, 2]) < task.grasp_tol_z_m
    at_grasp = (aligned | closing) & level
    low_and_off = (xy_err > 2 * task.grasp_align_tol_m) & (sc.ee[:, 2] < hover[:, 2] - 0.02)
    rise = np.column_stack([sc.ee[:, :2], hover[:, 2]])
    target = np.where((aligned & opened)[:, None], sc.ring, hover)
    target = np.where(low_and_off[:, None], rise, target)
    target = np.where(at_grasp[:, None], sc.ring, target)
    grip = np.where(at_grasp, panda.GRIPPER_CLOSED, panda.GRIPPER_OPEN)
    return target, sc.ee_yaw + turn, grip


def _insert(task: InsertOntoSquarePeg, sc: Scene, v: Views) -> Targets:
    """Ring held: lift above the pegs, turn and centre it over the target, lower it."""
    half_h = task.ring_height_m / 2
    offset = sc.ring - sc.ee
    turn = wrap_quarter_turn(sc.peg_yaw - sc.ring_yaw)
    xy_err = np.linalg.norm(sc.peg[:, :2] - sc.ring[:, :2], axis=1)
    bottom = sc.ring[:, 2] - half_h
    carry_z = task.peg_top_m + task.carry_clearance_m + half_h
    # Aim a little below the success depth, so that the last millimetres are not slow.
    down_z = task.peg_top_m - task.insert_depth_m - 0.005 + half_h
    lined_up = (xy_err < task.align_tol_m) & (np.abs(turn) < task.yaw_tol_rad)
    # Once the hole is around the peg, keep going down whatever the small errors.
    going_down = (lined_up & (bottom > task.peg_top_m)) | task.around_target(v)
    low = bottom < task.peg_top_m + task.carry_clearance_m / 2
    goal_xy = np.where((low & ~going_down)[:, None], sc.ring[:, :2], sc.peg[:, :2])
    goal_z = np.where(going_down, down_z, carry_z)
    goal = np.column_stack([goal_xy, goal_z]) - offset
    return goal, sc.ee_yaw + turn, np.full(len(sc.ee), panda.GRIPPER_CLOSED)


def _retreat(task: InsertOntoSquarePeg, sc: Scene) -> Targets:
    """Ring inserted: open, then rise straight up."""
    opened = sc.gap > 2 * task.ring_outer_half_m + task.release_gap_m
    up = np.column_stack([sc.ee[:, :2], sc.ring[:, 2] + task.retreat_m])
    target = np.where(opened[:, None], up, sc.ee)
    return target, sc.ee_yaw, np.full(len(sc.ee), panda.GRIPPER_OPEN)
