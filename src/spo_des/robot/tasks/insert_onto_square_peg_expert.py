"""The InsertOntoSquarePeg expert's decision: where the gripper goes next, read off the state.

Pure like StackBlocks' expert: the phase (ring loose, held, around the peg) comes from
the state alone, one state at a time, in plain floats (``Task.row``).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from spo_des.robot import panda
from spo_des.robot.control import Target
from spo_des.robot.geometry import distance_xy, wrap_quarter_turn
from spo_des.robot.task import Row
from spo_des.robot.tasks.grasping import GraspScene

if TYPE_CHECKING:
    from spo_des.robot.tasks.insert_onto_square_peg import InsertOntoSquarePeg


def expert_target(task: InsertOntoSquarePeg, v: Row) -> Target:
    """Target gripper position, heading and gripper command for the state ``v``."""
    sc = GraspScene.of(task, v, "ring", "target_peg")
    if task.inserted(v):
        return _retreat(task, sc)
    if task.held(v):
        return _insert(task, sc, v)
    return _pick(task, sc)


def _pick(task: InsertOntoSquarePeg, sc: GraspScene) -> Target:
    """Ring loose: hover over it, open, line up, descend, close across its outside."""
    align, turned = task.grasp_align_tol_m, task.grasp_yaw_tol_rad
    return task.pick(sc, task.hover_m, align, turned, closing=2, width_m=2 * task.ring_outer_half_m)


def _insert(task: InsertOntoSquarePeg, sc: GraspScene, v: Row) -> Target:
    """Ring held: lift above the pegs, turn and centre it over the target, lower it."""
    half_h = task.ring_height_m / 2
    turn = wrap_quarter_turn(sc.goal_yaw - sc.item_yaw)
    xy_err = distance_xy(sc.goal, sc.item)
    bottom = sc.item[2] - half_h
    carry_z = task.peg_top_m + task.carry_clearance_m + half_h
    # Aim a little below the success depth, so that the last millimetres are not slow.
    down_z = task.peg_top_m - task.insert_depth_m - 0.005 + half_h
    lined_up = xy_err < task.align_tol_m and abs(turn) < task.yaw_tol_rad
    # Once the hole is around the peg, keep going down whatever the small errors.
    going_down = (lined_up and bottom > task.peg_top_m) or task.around_target(v)
    low = bottom < task.peg_top_m + task.carry_clearance_m / 2
    goal_x, goal_y = sc.item[:2] if low and not going_down else sc.goal[:2]
    goal = [goal_x, goal_y, down_z if going_down else carry_z]
    # The ring hangs where it is in the hand: move the gripper by the ring's offset.
    hand = [g - (r - e) for g, r, e in zip(goal, sc.item, sc.ee, strict=True)]
    return hand, sc.ee_yaw + turn, panda.GRIPPER_CLOSED


def _retreat(task: InsertOntoSquarePeg, sc: GraspScene) -> Target:
    """Ring inserted: open, then rise straight up."""
    opened = sc.gap > 2 * task.ring_outer_half_m + task.release_gap_m
    up = [sc.ee[0], sc.ee[1], sc.item[2] + task.retreat_m]
    return up if opened else sc.ee, sc.ee_yaw, panda.GRIPPER_OPEN
