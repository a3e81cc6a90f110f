"""The StackBlocks expert's decision: where the gripper goes next, read off the state.

Pure: the phase is derived from the state alone (is the cube held? over the base?
resting on it?), so the cloud can query it on predicted states. One state at a time,
in plain floats (``Task.row``).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from spo_des.robot import panda
from spo_des.robot.control import Target
from spo_des.robot.geometry import distance_xy, wrap_quarter_turn
from spo_des.robot.task import Row
from spo_des.robot.tasks.grasping import GraspScene

if TYPE_CHECKING:
    from spo_des.robot.tasks.stack_blocks import StackBlocks


def expert_target(task: StackBlocks, v: Row) -> Target:
    """Target gripper position, heading and gripper command for the state ``v``."""
    sc = GraspScene.of(task, v, "block", "base")
    if task.held(v):
        return _carry(task, sc)
    if task.on_base(v):
        return _retreat(task, sc)
    return _pick(task, sc)


def _pick(task: StackBlocks, sc: GraspScene) -> Target:
    """Cube not held: hover over it, open, line up, descend, close around its centre."""
    # Once closing, the cube may shift a little under the pads: 2.5 tolerances.
    return task.pick(
        sc, task.hover_m, task.align_tol_m, task.yaw_tol_rad, closing=2.5, width_m=task.block_size_m
    )


def _carry(task: StackBlocks, sc: GraspScene) -> Target:
    """Cube held: lift clear of the base, carry over it, lower it, open on contact."""
    half = task.block_size_m / 2
    carry_z = task.base_top_m + half + task.carry_clearance_m
    place_z = task.base_top_m + half + task.place_height_m
    over = distance_xy(sc.goal, sc.item) < task.align_tol_m
    low = sc.item[2] - half < task.base_top_m + task.lift_clear_m
    goal_x, goal_y = sc.item[:2] if low and not over else sc.goal[:2]
    goal = [goal_x, goal_y, place_z if over else carry_z]
    # The cube hangs where it is in the hand: move the gripper by the cube's offset.
    hand = [g - (b - e) for g, b, e in zip(goal, sc.item, sc.ee, strict=True)]
    # Turn the cube's faces parallel to the base's, the nearest way modulo 90°.
    yaw = sc.ee_yaw + wrap_quarter_turn(sc.goal_yaw - sc.item_yaw)
    down = over and sc.item[2] - place_z < task.release_height_tol_m
    return hand, yaw, panda.GRIPPER_OPEN if down else panda.GRIPPER_CLOSED


def _retreat(task: StackBlocks, sc: GraspScene) -> Target:
    """Cube resting on the base, not held: open fully, then rise straight up."""
    opened = sc.gap > task.block_size_m + task.release_gap_m
    up = [sc.ee[0], sc.ee[1], sc.item[2] + task.retreat_m]
    return up if opened else sc.ee, sc.ee_yaw, panda.GRIPPER_OPEN
