"""The StackBlocks expert's decision: where the gripper goes next, read off the state.

Pure and batched: every row's phase is derived from that row alone (is the cube held?
over the base? resting on it?), so the cloud can query it on predicted states. The
phases are computed for all rows and the applicable one is selected per row.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from spo_des.models.protocols import BoolArray, FloatArray
from spo_des.robot import panda
from spo_des.robot.geometry import wrap_quarter_turn, yaw_of

if TYPE_CHECKING:
    from spo_des.robot.tasks.stack_blocks import StackBlocks

Views = dict[str, FloatArray]
Targets = tuple[FloatArray, FloatArray, FloatArray]


@dataclass(frozen=True)
class Scene:
    """What every phase reads, computed once per call: positions, headings, finger gap."""

    ee: FloatArray
    block: FloatArray
    base: FloatArray
    ee_yaw: FloatArray
    block_yaw: FloatArray
    base_yaw: FloatArray
    gap: FloatArray
    closed: BoolArray

    @classmethod
    def of(cls, task: StackBlocks, v: Views) -> Scene:
        """Read the scene off the state views."""
        return cls(
            ee=v["ee_pose"][:, :3],
            block=v["block.pose"][:, :3],
            base=v["base.pose"][:, :3],
            ee_yaw=yaw_of(v["ee_pose"][:, 3:]),
            block_yaw=yaw_of(v["block.pose"][:, 3:]),
            base_yaw=yaw_of(v["base.pose"][:, 3:]),
            gap=v["fingers"].sum(axis=1) - task.finger_gap_offset_m,
            closed=v["gripper_cmd"][:, 0] < 0,
        )


def expert_targets(task: StackBlocks, v: Views) -> Targets:
    """Target gripper position ``[N, 3]``, heading ``[N]`` and gripper command ``[N]``."""
    sc = Scene.of(task, v)
    held = task._held(v)
    resting = task._on_base(v) & ~held
    pos, yaw, grip = _pick(task, sc)
    for mask, (p, y, g) in ((held, _carry(task, sc)), (resting, _retreat(task, sc))):
        pos = np.where(mask[:, None], p, pos)
        yaw = np.where(mask, y, yaw)
        grip = np.where(mask, g, grip)
    return pos, yaw, grip


def _pick(task: StackBlocks, sc: Scene) -> Targets:
    """Cube not held: hover over it, open, line up, descend, close around its centre."""
    turn = wrap_quarter_turn(sc.block_yaw - sc.ee_yaw)
    xy_err = np.linalg.norm(sc.block[:, :2] - sc.ee[:, :2], axis=1)
    hover = sc.block + np.array([0.0, 0.0, task.hover_m])
    aligned = (xy_err < task.align_tol_m) & (np.abs(turn) < task.yaw_tol_rad)
    opened = sc.gap > task.block_size_m + task.release_gap_m
    # Once closing (a commanded state), the cube may shift a little under the pads: keep
    # squeezing rather than reopening, so the grasp does not chatter.
    closing = sc.closed & (xy_err < 2.5 * task.align_tol_m)
    level = np.abs(sc.ee[:, 2] - sc.block[:, 2]) < task.grasp_tol_z_m
    at_grasp = (aligned | closing) & level
    # Rise before moving sideways, so the open fingers never sweep through the cube.
    low_and_off = (xy_err > 2 * task.align_tol_m) & (sc.ee[:, 2] < hover[:, 2] - 0.02)
    rise = np.column_stack([sc.ee[:, :2], hover[:, 2]])
    target = np.where((aligned & opened)[:, None], sc.block, hover)
    target = np.where(low_and_off[:, None], rise, target)
    target = np.where(at_grasp[:, None], sc.block, target)
    grip = np.where(at_grasp, panda.GRIPPER_CLOSED, panda.GRIPPER_OPEN)
    return target, sc.ee_yaw + turn, grip


def _carry(task: StackBlocks, sc: Scene) -> Targets:
    """Cube held: lift clear of the base, carry over it, lower it, open on contact."""
    half = task.block_size_m / 2
    offset = sc.block - sc.ee
    carry_z = task.base_top_m + half + task.carry_clearance_m
    place_z = task.base_top_m + half + task.place_height_m
    over = np.linalg.norm(sc.base[:, :2] - sc.block[:, :2], axis=1) < task.align_tol_m
    low = sc.block[:, 2] - half < task.base_top_m + task.lift_clear_m
    goal_xy = np.where((low & ~over)[:, None], sc.block[:, :2], sc.base[:, :2])
    goal = np.column_stack([goal_xy, np.where(over, place_z, carry_z)]) - offset
    # Turn the cube's faces parallel to the base's, the nearest way modulo 90°.
    yaw = sc.ee_yaw + wrap_quarter_turn(sc.base_yaw - sc.block_yaw)
    down = over & (sc.block[:, 2] - place_z < task.release_height_tol_m)
    return goal, yaw, np.where(down, panda.GRIPPER_OPEN, panda.GRIPPER_CLOSED)


def _retreat(task: StackBlocks, sc: Scene) -> Targets:
    """Cube resting on the base, not held: open fully, then rise straight up."""
    opened = sc.gap > task.block_size_m + task.release_gap_m
    up = np.column_stack([sc.ee[:, :2], sc.block[:, 2] + task.retreat_m])
    target = np.where(opened[:, None], up, sc.ee)
    return target, sc.ee_yaw, np.full(len(sc.ee), panda.GRIPPER_OPEN)
