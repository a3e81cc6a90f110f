"""PutAllGroceriesInCupboard, after RLBench's task of the same name."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, ClassVar, NamedTuple

import numpy as np

from spo_des.models.protocols import FloatArray
from spo_des.robot.control import CartesianGains, Target
from spo_des.robot.geometry import distance_xy, from_euler
from spo_des.robot.task import ROBOT_VARIANCE_FLOOR, Row, SceneObject
from spo_des.robot.tasks.grasping import GraspingTask
from spo_des.robot.tasks.put_groceries_in_cupboard_expert import (
    Scene,
    carry_heading,
    current_item,
    expert_target,
    half_turn_error,
    pick_heading,
)
from spo_des.robot.tasks.put_groceries_in_cupboard_scene import (
    GROCERIES,
    Cupboard,
    build_cupboard,
    build_grocery,
    row_layout,
)

if TYPE_CHECKING:
    from spo_des.robot.world import World


class ItemConstants(NamedTuple):
    """What the success test and the expert need to know about one item."""

    #: Half the width across the narrow side, the one the gripper closes across.
    half_w: float
    half_h: float
    #: Height of the grasp point above the item's bottom.
    grasp: float
    #: Centre of the item's slot on the shelf, in the cupboard's frame.
    slot: tuple[float, float]
    round_: bool


class PutGroceriesInCupboard(GraspingTask):
    """Move seven grocery items from the table onto a cupboard's shelf, one by one.

    Description:
        Seven items of simple geometry stand on the table (``GROCERIES``: crackers,
        chocolate and strawberry jello, sugar and spam as boxes; soup and mustard as
        octagonal cans, see ``build_grocery``), each at most 5.5 cm across its narrow
        side so that the Panda's 8 cm opening takes it. A static cupboard
        (``cupboard``: two side walls, a back wall and a shelf
        ``Cupboard.shelf_top_m`` above the table; open at the front and, so that a
        top-down grasp can reach the shelf, at the top) stands behind them. Each
        item has its own slot on the shelf. The expert takes the items in the order
        of ``GROCERIES``, skipping those already inside: grasps the current one from
        above across its narrow side, lifts it above everything, carries it to the
        front of its slot, slides it in, sets it on the shelf and lets go.
    Randomizations:
        The cupboard's position within ``cupboard_x_m`` × ``cupboard_y_m``. The items
        stand in one row across the table in a random order (a permutation), at
        ``row_x_m`` ± ``row_jitter_m``, with yaw ±``yaw_jitter_rad``; the free length of
        the row is split at random between the gaps, each at least ``min_gap_m``, so
        no two items touch and the open hand (20 cm wide along its finger axis,
        which points along the row's normal) never sweeps over a neighbour.
    Success conditions:
        Every item's centre lies inside the cupboard's inner volume and no item is
        held; the gripper is commanded open and its fingers are apart by more than
        the width of any item between them plus ``release_gap_m``. Sub-goals: the
        number of items inside and not held (0–7).
    """

    name: ClassVar[str] = "put_groceries_in_cupboard"
    objects: ClassVar[tuple[SceneObject, ...]] = (
        *(SceneObject(item.name, movable=True) for item in GROCERIES),
        SceneObject("cupboard", movable=False),
    )
    n_subgoals: ClassVar[int] = len(GROCERIES)
    #: Same weights' reasoning and ε = 1 as StackBlocks: one floor per physical
    #: resolution, ε between ordinary actuation noise and a dropped item. With seven
    #: items the tube has 91 item components, but the six that stand still at any
    #: time sit at their floors (1 cm, 0.1 m/s), so their contribution stays near
    #: zero unless one is knocked over; a knocked item (≥ 2 cm) alone breaks ε = 1.
    epsilon_default: ClassVar[float] = 1.0
    variance_floor: ClassVar[dict[str, float]] = {
        **ROBOT_VARIANCE_FLOOR,
        **{f"{item.name}.pose": 1e-4 for item in GROCERIES},
        **{f"{item.name}.vel": 1e-2 for item in GROCERIES},
        "cupboard.pose": 1e-4,
    }

    cupboard_geometry = Cupboard()
    cupboard_x_m = (0.55, 0.57)
    cupboard_y_m = (-0.02, 0.02)
    row_x_m = 0.40
    row_jitter_m = 0.015
    row_half_length_m = 0.36
    yaw_jitter_rad = 0.12
    min_gap_m = 0.03

    release_gap_m = 0.01
    #: Tall items are grasped this far below their top; short ones at their centre.
    grasp_below_top_m = 0.025
    #: The hand's underside is this far above the grasp point (measured on the URDF).
    hand_above_grasp_m = 0.035
    fingertip_depth_m = 0.0115
    clearance_m = 0.015
    align_tol_m = 0.004
    yaw_tol_rad = 0.05
    grasp_tol_z_m = 0.005
    lane_tol_m = 0.012
    release_height_tol_m = 0.004
    #: Faster than StackBlocks' default so that seven items fit well inside 3000 ticks.
    gains: ClassVar[CartesianGains | None] = CartesianGains(kp_pos_per_s=7.0, v_max_m_s=0.35)

    def __init__(self) -> None:
        super().__init__()
        self._items = _item_constants()
        self._pose_names = tuple(f"{item.name}.pose" for item in GROCERIES)

    def build_scene(self, world: World) -> None:
        """Seven primitive-shape items and the cupboard as one multi-shape static body."""
        cid = world.client
        for item in GROCERIES:
            world.add_object(item.name, build_grocery(item, cid))
        world.add_object("cupboard", build_cupboard(self.cupboard_geometry, cid))
        self.init_episode(world, np.random.default_rng(0))

    def init_episode(self, world: World, rng: np.random.Generator) -> None:
        """Cupboard jittered, items in a random order along one row (see Randomizations)."""
        cup_xy = rng.uniform(
            [self.cupboard_x_m[0], self.cupboard_y_m[0]],
            [self.cupboard_x_m[1], self.cupboard_y_m[1]],
        )
        world.place("cupboard", [float(cup_xy[0]), float(cup_xy[1]), 0.0, 0.0, 0.0, 0.0, 1.0])
        layout = row_layout(
            rng,
            row_x_m=self.row_x_m,
            jitter_m=self.row_jitter_m,
            half_length_m=self.row_half_length_m,
            yaw_jitter_rad=self.yaw_jitter_rad,
            min_gap_m=self.min_gap_m,
        )
        for item, (x, y, yaw) in zip(GROCERIES, layout, strict=True):
            world.place(item.name, [x, y, item.half_extents_m[2], *from_euler(0.0, 0.0, yaw)])

    def item_poses(self, v: Row) -> list[list[float]]:
        """The items' poses (7 values each) in ``GROCERIES`` order."""
        return [v[name] for name in self._pose_names]

    def between_pads(self, v: Row) -> list[bool]:
        """Per item: centred between the finger pads, within its own height."""
        ee = v["ee_pose"]
        return [
            distance_xy(pose, ee) < 0.015 and abs(pose[2] - ee[2]) < item.half_h
            for pose, item in zip(self.item_poses(v), self._items, strict=True)
        ]

    def held(self, v: Row) -> list[bool]:
        """Per item: fingers commanded closed and squeezing the item between the pads."""
        gap = self.pad_gap(v)
        closed = self.gripper_closed(v)
        return [
            between and closed and 2 * item.half_w - 0.01 < gap < 2 * item.half_w + 0.004
            for between, item in zip(self.between_pads(v), self._items, strict=True)
        ]

    def inside(self, v: Row) -> list[bool]:
        """Per item: its centre in the cupboard's inner volume, and not held."""
        cup = v["cupboard.pose"]
        return [
            not held and self._in_cupboard(pose, cup)
            for pose, held in zip(self.item_poses(v), self.held(v), strict=True)
        ]

    def _in_cupboard(self, pose: list[float], cupboard: list[float]) -> bool:
        """The centre of ``pose`` inside the inner volume of the cupboard at ``cupboard``."""
        rel = [p - c for p, c in zip(pose[:3], cupboard[:3], strict=True)]
        return self.cupboard_geometry.contains(rel)

    def evaluate(self, state: FloatArray) -> tuple[bool, int]:
        """(all inside and released, number of items inside)."""
        v = self.row(state)
        inside = self.inside(v)
        gap = self.pad_gap(v)
        between = self.between_pads(v)
        widths = [2 * item.half_w for item, b in zip(self._items, between, strict=True) if b]
        apart = gap > max([0.0, *widths]) + self.release_gap_m
        released = v["gripper_cmd"][0] > 0 and apart
        return all(inside) and released, sum(inside)

    def item_constants(self) -> tuple[ItemConstants, ...]:
        """Per-item constants in ``GROCERIES`` order (see ``_item_constants``)."""
        return self._items

    #: ``policy_features``' width: two offsets of 3, the heading error as itself and
    #: sin/cos of twice it, the item's depth into the cupboard and its bottom's height,
    #: the current item one-hot, held, done.
    n_policy_features: ClassVar[int] = 2 * 3 + 3 + 2 + len(GROCERIES) + 2

    def policy_features(self, states: FloatArray) -> FloatArray:
        """The current item's geometry, the item chosen as the expert chooses it.

        Per state (``current_item``: the item held, else the first of ``GROCERIES`` not
        inside): gripper → its grasp point, its set-down point in its slot − the item
        (slot x, y; shelf height + half height − z), the expert's heading error for the
        phase (``half_turn_error`` of the pick or carry heading − the gripper's yaw) and
        sin/cos of twice it, the item's x past the cupboard's open front, its bottom's
        height, which item it is (one-hot: the constants differ), held, done. Only the
        current item: the expert reads no other, and six more items' offsets per scene
        are inputs a network can tell the training scenes apart by.
        """
        states = np.atleast_2d(states)
        out = np.empty((states.shape[0], self.n_policy_features))
        for i, state in enumerate(states):
            out[i] = self._current_features(self.row(state))
        return out

    def _current_features(self, v: Row) -> list[float]:
        """``policy_features`` of one state row."""
        current = current_item(self, v)
        sc = Scene.of(self, v, current.item)
        grasp_z = sc.item[2] - sc.half_h + sc.grasp
        to_grasp = [sc.item[0] - sc.ee[0], sc.item[1] - sc.ee[1], grasp_z - sc.ee[2]]
        set_down_z = self.cupboard_geometry.shelf_top_m + sc.half_h
        to_slot = [sc.slot[0] - sc.item[0], sc.slot[1] - sc.item[1], set_down_z - sc.item[2]]
        if current.done:
            err = 0.0  # the retreat keeps the heading
        else:
            heading = carry_heading(sc) if current.held else pick_heading(sc)
            err = half_turn_error(heading - sc.ee_yaw)
        which = [0.0] * len(GROCERIES)
        if not current.done:
            which[current.item] = 1.0
        return [
            *to_grasp,
            *to_slot,
            err,
            math.sin(2 * err),
            math.cos(2 * err),
            sc.item[0] - sc.front_x,
            sc.item[2] - sc.half_h,
            *which,
            float(current.held),
            float(current.done),
        ]

    def expert_target(self, v: Row) -> Target:
        """One item at a time: the gripper's next target, its phase read off the state row."""
        return expert_target(self, v)


def _item_constants() -> tuple[ItemConstants, ...]:
    """Each item's half width (grasp axis) and height, grasp height, slot and shape."""
    task = PutGroceriesInCupboard
    slots = task.cupboard_geometry.slots([g.half_extents_m[1] for g in GROCERIES]).tolist()
    out = []
    for item, (slot_x, slot_y) in zip(GROCERIES, slots, strict=True):
        half_w, _, half_h = item.half_extents_m
        grasp = max(half_h, 2 * half_h - task.grasp_below_top_m)
        out.append(ItemConstants(half_w, half_h, grasp, (slot_x, slot_y), item.shape == "can"))
    return tuple(out)
