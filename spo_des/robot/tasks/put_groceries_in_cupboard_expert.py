"""The PutGroceriesInCupboard expert's decision: where the gripper goes next.

Pure and batched: each row picks its current item from that row alone (the item held,
else the first item of ``GROCERIES`` not yet inside), then the phase for that item
(pick, carry, retreat) exactly as the single-object experts do. Headings are folded
into [0, π) (every item is symmetric under a half turn about its axis) so that the
seventh item asks no more of joint 7 than the first.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from spo_des.models.protocols import BoolArray, FloatArray
from spo_des.robot import panda
from spo_des.robot.geometry import yaw_of
from spo_des.robot.tasks.put_groceries_in_cupboard_scene import GROCERIES

if TYPE_CHECKING:
    from spo_des.robot.tasks.put_groceries_in_cupboard import PutGroceriesInCupboard

Views = dict[str, FloatArray]
Targets = tuple[FloatArray, FloatArray, FloatArray]

TALLEST_M = max(2 * g.half_extents_m[2] for g in GROCERIES)


def half_turn_error(angle: FloatArray) -> FloatArray:
    """``angle`` folded into [−π/2, π/2): a heading error modulo a half turn."""
    return (angle + np.pi / 2) % np.pi - np.pi / 2


@dataclass(frozen=True)
class Scene:
    """The current item of every row and what the phases read about it."""

    ee: FloatArray
    ee_yaw: FloatArray
    item: FloatArray
    item_yaw: FloatArray
    half_w: FloatArray
    half_h: FloatArray
    grasp: FloatArray
    round_: BoolArray
    slot: FloatArray
    front_x: FloatArray
    gap: FloatArray
    closed: BoolArray

    @classmethod
    def of(cls, task: PutGroceriesInCupboard, v: Views, current: FloatArray) -> Scene:
        """Gather the current item's pose and constants per row."""
        arrays = task.item_arrays()
        rows = np.arange(len(current))
        item = v["items"][rows, current]
        cup = v["cupboard.pose"][:, :2]
        return cls(
            ee=v["ee_pose"][:, :3],
            ee_yaw=yaw_of(v["ee_pose"][:, 3:]),
            item=item[:, :3],
            item_yaw=yaw_of(item[:, 3:]),
            half_w=arrays["half_w"][current],
            half_h=arrays["half_h"][current],
            grasp=arrays["grasp"][current],
            round_=arrays["round"][current],
            slot=cup + arrays["slot"][current],
            front_x=cup[:, 0],
            gap=v["fingers"].sum(axis=1) - task.finger_gap_offset_m,
            closed=v["gripper_cmd"][:, 0] < 0,
        )

    def fully_open(self) -> BoolArray:
        """Fingers (nearly) at their full opening."""
        return self.gap > 2 * panda.FINGER_OPEN_M - 0.01


def expert_targets(task: PutGroceriesInCupboard, v: Views) -> Targets:
    """Target gripper position ``[N, 3]``, heading ``[N]`` and gripper command ``[N]``."""
    held = task.held(v)
    inside = task.inside(v)
    current = np.where(held.any(axis=1), held.argmax(axis=1), (~inside).argmax(axis=1))
    sc = Scene.of(task, v, current)
    holding: BoolArray = np.asarray(held.any(axis=1))
    finished: BoolArray = np.asarray(inside.all(axis=1))
    pos, yaw, grip = _pick(task, sc)
    for mask, (p, y, g) in ((holding, _carry(task, sc)), (finished, _retreat(task, sc))):
        pos = np.where(mask[:, None], p, pos)
        yaw = np.where(mask, y, yaw)
        grip = np.where(mask, g, grip)
    return pos, yaw, grip


def _travel_z(task: PutGroceriesInCupboard) -> float:
    """Empty-hand travel height: fingertips clear of the tallest item on the shelf."""
    shelf = task.cupboard_geometry.shelf_top_m
    return shelf + TALLEST_M + task.clearance_m + task.fingertip_depth_m


def _pick(task: PutGroceriesInCupboard, sc: Scene) -> Targets:
    """Item loose: travel high above it, turn, open, descend, close across its narrow side."""
    # A can is an octagon: close on two opposite flats (the nearest pair, every 45°).
    can_heading = np.pi / 2 + (sc.item_yaw + np.pi / 8) % (np.pi / 4) - np.pi / 8
    heading = np.where(sc.round_, can_heading, (sc.item_yaw + np.pi / 2) % np.pi)
    yaw_ok = np.abs(half_turn_error(heading - sc.ee_yaw)) < task.yaw_tol_rad
    xy_err = np.linalg.norm(sc.item[:, :2] - sc.ee[:, :2], axis=1)
    travel_z = _travel_z(task)
    grasp_pt = np.column_stack([sc.item[:, :2], sc.item[:, 2] - sc.half_h + sc.grasp])
    opened = sc.fully_open()
    below = sc.ee[:, 2] < travel_z - 0.01
    descend = (
        opened & yaw_ok & ((xy_err < task.align_tol_m) | (below & (xy_err < 2 * task.align_tol_m)))
    )
    closing = sc.closed & (xy_err < 2 * task.align_tol_m)
    level = np.abs(sc.ee[:, 2] - grasp_pt[:, 2]) < task.grasp_tol_z_m
    at_grasp = (descend | closing) & level
    far_and_low = (xy_err > 2 * task.align_tol_m) & (sc.ee[:, 2] < travel_z - 0.02)
    # Rise straight up before moving sideways, and only once open (an item just let go).
    rise = np.where(
        opened[:, None], np.column_stack([sc.ee[:, :2], np.full(len(sc.ee), travel_z)]), sc.ee
    )
    target = np.column_stack([sc.item[:, :2], np.full(len(sc.ee), travel_z)])
    target = np.where(descend[:, None], grasp_pt, target)
    target = np.where(far_and_low[:, None], rise, target)
    target = np.where(at_grasp[:, None], grasp_pt, target)
    grip = np.where(at_grasp, panda.GRIPPER_CLOSED, panda.GRIPPER_OPEN)
    return target, heading, grip


def _carry(task: PutGroceriesInCupboard, sc: Scene) -> Targets:
    """Item held: lift above everything, go to the front of its slot, slide in, set down."""
    cup = task.cupboard_geometry
    bottom = sc.item[:, 2] - sc.half_h
    # The hand's underside must pass over the tallest item already on the shelf.
    shelf_clear = cup.shelf_top_m + TALLEST_M + task.clearance_m
    carry_bottom = np.maximum(
        TALLEST_M + task.clearance_m, shelf_clear - sc.grasp - task.hand_above_grasp_m
    )
    dy = np.abs(sc.item[:, 1] - sc.slot[:, 1])
    entered = sc.item[:, 0] > sc.front_x
    in_lane = (dy < task.lane_tol_m) | (entered & (dy < 2 * task.lane_tol_m))
    over = in_lane & (np.abs(sc.item[:, 0] - sc.slot[:, 0]) < task.lane_tol_m)
    stage = np.column_stack([sc.front_x - sc.half_w - 0.04, sc.slot[:, 1]])
    goal_xy = np.where(in_lane[:, None], sc.slot, stage)
    low = bottom < carry_bottom - 0.02
    # Lift straight up off the table first (a tall can tips if dragged while low).
    goal_xy = np.where((low & ~entered)[:, None], sc.item[:, :2], goal_xy)
    place_bottom = cup.shelf_top_m + 0.002
    goal_bottom = np.where(over, place_bottom, carry_bottom)
    goal = np.column_stack([goal_xy, goal_bottom + sc.half_h]) - (sc.item - sc.ee)
    heading = np.where(sc.round_, np.pi / 2, (sc.ee_yaw - sc.item_yaw) % np.pi)
    down = over & (bottom - cup.shelf_top_m < task.release_height_tol_m)
    return goal, heading, np.where(down, panda.GRIPPER_OPEN, panda.GRIPPER_CLOSED)


def _retreat(task: PutGroceriesInCupboard, sc: Scene) -> Targets:
    """Everything inside: open fully, then rise to the travel height."""
    up = np.column_stack([sc.ee[:, :2], np.full(len(sc.ee), _travel_z(task))])
    target = np.where(sc.fully_open()[:, None], up, sc.ee)
    return target, sc.ee_yaw, np.full(len(sc.ee), panda.GRIPPER_OPEN)
