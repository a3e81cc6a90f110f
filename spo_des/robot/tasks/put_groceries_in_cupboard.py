"""PutAllGroceriesInCupboard, after RLBench's task of the same name."""

from __future__ import annotations

from typing import TYPE_CHECKING, ClassVar

import numpy as np

from spo_des.models.protocols import BoolArray, FloatArray
from spo_des.robot.control import CartesianGains, TopDownGrasper
from spo_des.robot.geometry import from_euler
from spo_des.robot.task import ROBOT_VARIANCE_FLOOR, SceneObject, Task
from spo_des.robot.tasks.put_groceries_in_cupboard_expert import expert_targets
from spo_des.robot.tasks.put_groceries_in_cupboard_scene import (
    GROCERIES,
    Cupboard,
    build_cupboard,
    build_grocery,
    row_layout,
)

if TYPE_CHECKING:
    from spo_des.robot.world import World


class PutGroceriesInCupboard(Task):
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

    #: Gap between the finger pads is the finger sum minus this (as for StackBlocks).
    finger_gap_offset_m = 0.0022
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
    gains = CartesianGains(kp_pos_per_s=7.0, v_max_m_s=0.35)

    def __init__(self) -> None:
        self._grasper = TopDownGrasper(self.gains)
        self._item_arrays = _item_arrays()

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
            quat = from_euler(np.array(0.0), np.array(0.0), np.array(yaw))
            world.place(item.name, [x, y, item.half_extents_m[2], *(float(v) for v in quat)])

    def views(self, states: FloatArray) -> dict[str, FloatArray]:
        """Named column views of ``states[N, d_s]``, plus ``items``: poses ``[N, 7, 7]``."""
        comps = self.components()
        out = {comp: states[:, sl] for comp, sl in comps.items()}
        out["items"] = np.stack([out[f"{item.name}.pose"] for item in GROCERIES], axis=1)
        return out

    def between_pads(self, v: dict[str, FloatArray]) -> BoolArray:
        """``[N, 7]``: item centred between the finger pads, within its own height."""
        rel = v["items"][:, :, :3] - v["ee_pose"][:, None, :3]
        half_h = self._item_arrays["half_h"]
        return (np.linalg.norm(rel[:, :, :2], axis=2) < 0.015) & (np.abs(rel[:, :, 2]) < half_h)

    def held(self, v: dict[str, FloatArray]) -> BoolArray:
        """``[N, 7]``: fingers commanded closed and squeezing the item between the pads."""
        gap = (v["fingers"].sum(axis=1) - self.finger_gap_offset_m)[:, None]
        width = 2 * self._item_arrays["half_w"]
        squeezing = (gap < width + 0.004) & (gap > width - 0.01)
        return self.between_pads(v) & squeezing & (v["gripper_cmd"][:, :1] < 0)

    def inside(self, v: dict[str, FloatArray]) -> BoolArray:
        """``[N, 7]``: item centre in the cupboard's inner volume and not held."""
        rel = v["items"][:, :, :3] - v["cupboard.pose"][:, None, :3]
        return self.cupboard_geometry.contains(rel) & ~self.held(v)

    def evaluate(self, state: FloatArray) -> tuple[bool, int]:
        """(all inside and released, number of items inside)."""
        v = self.views(state[None, :])
        inside = self.inside(v)[0]
        gap = float(v["fingers"][0].sum()) - self.finger_gap_offset_m
        widths = 2 * self._item_arrays["half_w"][self.between_pads(v)[0]]
        apart = gap > float(np.max(widths, initial=0.0)) + self.release_gap_m
        released = float(v["gripper_cmd"][0, 0]) > 0 and apart
        return bool(inside.all() and released), int(inside.sum())

    def item_arrays(self) -> dict[str, FloatArray]:
        """Per-item constants as arrays in ``GROCERIES`` order (see ``_item_arrays``)."""
        return self._item_arrays

    def expert(self, states: FloatArray) -> FloatArray:
        """Scripted pick-and-place, one item at a time, its phase read off each state."""
        v = self.views(states)
        return self._grasper.action(v, *expert_targets(self, v))

    def close(self) -> None:
        """Release the expert's kinematics client, if one was opened."""
        self._grasper.close()


def _item_arrays() -> dict[str, FloatArray]:
    """Half width (grasp axis), half height, grasp height above the bottom, slot, shape."""
    task = PutGroceriesInCupboard
    half_w = np.array([g.half_extents_m[0] for g in GROCERIES])
    half_h = np.array([g.half_extents_m[2] for g in GROCERIES])
    grasp = np.maximum(half_h, 2 * half_h - task.grasp_below_top_m)
    slots = task.cupboard_geometry.slots([g.half_extents_m[1] for g in GROCERIES])
    round_ = np.array([g.shape == "can" for g in GROCERIES])
    return {"half_w": half_w, "half_h": half_h, "grasp": grasp, "slot": slots, "round": round_}
