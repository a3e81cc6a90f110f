"""StackBlocks, after RLBench's task of the same name, reduced to one block on a base."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, ClassVar

import numpy as np

from spo_des.models.protocols import FloatArray
from spo_des.robot.bullet import pb
from spo_des.robot.control import TopDownGrasper
from spo_des.robot.geometry import distance_xy, from_euler, relative_features
from spo_des.robot.task import ROBOT_VARIANCE_FLOOR, Row, SceneObject, Task
from spo_des.robot.tasks.stack_blocks_expert import expert_target

if TYPE_CHECKING:
    from spo_des.robot.world import World


class StackBlocks(Task):
    """Pick up a cube and stack it on a fixed base block.

    Description:
        A 4.5 cm cube (``block``, 0.1 kg) lies on the table; a 6 × 6 × 4 cm base block
        (``base``, static) stands elsewhere. The robot grasps the cube from above,
        lifts it, carries it over the base, sets it down and lets go.
    Randomizations:
        The x, y position and yaw of both blocks, uniform over the reachable patch
        ``x ∈ workspace_x_m``, ``y ∈ workspace_y_m``, yaw in [−π/4, π/4); the centres are
        at least ``min_spacing_m`` apart (rejection sampling), so they never touch.
    Success conditions:
        The cube rests on the base (centre within ``place_tol_xy_m`` of the base's axis,
        bottom within ``place_tol_z_m`` of the base's top, speed below
        ``rest_speed_m_s``), the gripper is commanded open, its fingers are apart by
        more than the cube plus ``release_gap_m`` and the fingertips are above the
        cube's top (not touching it). Sub-goals, counted as the furthest stage the
        state shows: 1 grasped (the cube is held between closed fingers or off the
        table), 2 placed (resting on the base), 3 released (success).
    """

    name: ClassVar[str] = "stack_blocks"
    objects: ClassVar[tuple[SceneObject, ...]] = (
        SceneObject("block", movable=True),
        SceneObject("base", movable=False),
    )
    n_subgoals: ClassVar[int] = 3
    #: With W = 1/max(var, floor) from ``calibrate`` (e is then a root-sum of z-scores),
    #: measured on oracle chunks against an edge with actuation noise on the joint
    #: velocities: 0.02 rad/s noise gives e ≈ 0.33 median / 0.9 p95 (mostly hits),
    #: 0.05 rad/s gives e ≈ 0.85 median / 2.0–2.5 p95 (about half miss), and a cube
    #: that falls out of the grip (block.z 5 cm off) costs e ≈ 1.7 from that component
    #: alone. ε = 1 puts the tube between the first and the others.
    #: The paper's ε_base = 20 belongs to its own normalisation, not to this W.
    epsilon_default: ClassVar[float] = 1.0
    variance_floor: ClassVar[dict[str, float]] = {
        **ROBOT_VARIANCE_FLOOR,
        "block.pose": 1e-4,
        "block.vel": 1e-2,
        "base.pose": 1e-4,
    }

    block_size_m = 0.045
    block_mass_kg = 0.1
    block_friction = 0.8
    base_half_extents_m = (0.03, 0.03, 0.02)
    base_friction = 0.8
    workspace_x_m = (0.38, 0.62)
    workspace_y_m = (-0.22, 0.22)
    min_spacing_m = 0.15

    place_tol_xy_m = 0.02
    place_tol_z_m = 0.006
    rest_speed_m_s = 0.03
    release_gap_m = 0.01
    #: The fingertips reach this far below the grasp point.
    fingertip_depth_m = 0.0115

    hover_m = 0.08
    carry_clearance_m = 0.03
    retreat_m = 0.08
    align_tol_m = 0.006
    yaw_tol_rad = 0.05
    grasp_tol_z_m = 0.006
    lift_clear_m = 0.01
    place_height_m = 0.001
    release_height_tol_m = 0.003

    def __init__(self) -> None:
        self._grasper = TopDownGrasper()

    @property
    def base_top_m(self) -> float:
        """Height of the base block's top face above the table."""
        return 2 * self.base_half_extents_m[2]

    def policy_features(self, states: FloatArray) -> FloatArray:
        """block − gripper and base − block: offsets, and yaw mod 90° (sin/cos of 4Δyaw)."""
        c = self.components()
        pairs = [(c["block.pose"], c["ee_pose"]), (c["base.pose"], c["block.pose"])]
        return relative_features(states, pairs, symmetry=4)

    def build_scene(self, world: World) -> None:
        """A dynamic cube and a static base, as primitive shapes (no URDF to load)."""
        cid = world.client
        half = self.block_size_m / 2
        cube = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=[half] * 3, physicsClientId=cid)
        block = pb.createMultiBody(self.block_mass_kg, cube, physicsClientId=cid)
        pb.changeDynamics(block, -1, lateralFriction=self.block_friction, physicsClientId=cid)
        box = pb.createCollisionShape(
            pb.GEOM_BOX, halfExtents=list(self.base_half_extents_m), physicsClientId=cid
        )
        base = pb.createMultiBody(0.0, box, physicsClientId=cid)
        pb.changeDynamics(base, -1, lateralFriction=self.base_friction, physicsClientId=cid)
        world.add_object("block", block)
        world.add_object("base", base)
        self.init_episode(world, np.random.default_rng(0))

    def init_episode(self, world: World, rng: np.random.Generator) -> None:
        """Both blocks on the table at random spots and yaws, ``min_spacing_m`` apart."""
        lo = np.array([self.workspace_x_m[0], self.workspace_y_m[0]])
        hi = np.array([self.workspace_x_m[1], self.workspace_y_m[1]])
        block_xy = rng.uniform(lo, hi)
        base_xy = rng.uniform(lo, hi)
        while np.linalg.norm(base_xy - block_xy) < self.min_spacing_m:
            base_xy = rng.uniform(lo, hi)
        yaws = rng.uniform(-np.pi / 4, np.pi / 4, size=2)
        world.place("block", self._pose(block_xy, self.block_size_m / 2, yaws[0]))
        world.place("base", self._pose(base_xy, self.base_half_extents_m[2], yaws[1]))

    @staticmethod
    def _pose(xy: FloatArray, z: float, yaw: float) -> list[float]:
        """Upright pose at ``xy``, height ``z``, heading ``yaw``."""
        return [float(xy[0]), float(xy[1]), z, *from_euler(0.0, 0.0, float(yaw))]

    def on_base(self, v: Row) -> bool:
        """Cube centred over the base, its bottom on the base's top."""
        block, base = v["block.pose"], v["base.pose"]
        bottom = block[2] - self.block_size_m / 2
        return (
            distance_xy(block, base) < self.place_tol_xy_m
            and abs(bottom - self.base_top_m) < self.place_tol_z_m
        )

    def held(self, v: Row) -> bool:
        """Fingers closed on the cube, with the cube between the pads."""
        block, ee = v["block.pose"], v["ee_pose"]
        between = distance_xy(block, ee) < 0.015 and abs(block[2] - ee[2]) < 0.02
        gap = self.pad_gap(v)
        squeezing = self.block_size_m - 0.01 < gap < self.block_size_m + 0.004
        return between and squeezing and self.gripper_closed(v)

    def evaluate(self, state: FloatArray) -> tuple[bool, int]:
        """Success and the furthest sub-goal stage (see the class docstring)."""
        v = self.row(state)
        block = v["block.pose"]
        resting = math.hypot(*v["block.vel"][:3]) < self.rest_speed_m_s
        placed = self.on_base(v) and resting
        gap = self.pad_gap(v)
        tips_z = v["ee_pose"][2] - self.fingertip_depth_m
        released = (
            v["gripper_cmd"][0] > 0
            and gap > self.block_size_m + self.release_gap_m
            and tips_z > block[2] + self.block_size_m / 2
        )
        if placed and released:
            return True, 3
        if placed:
            return False, 2
        lifted = block[2] - self.block_size_m / 2 > 0.01
        return False, int(self.held(v) or lifted)

    def expert(self, states: FloatArray) -> FloatArray:
        """Scripted pick-and-place whose phase is read off each state (no memory)."""
        return self._grasper.act(map(self.row, states), lambda v: expert_target(self, v))

    def expert_command(self, states: FloatArray) -> FloatArray:
        """The expert's twist and gripper command (``Task.expert_command``)."""
        return self._grasper.commands(map(self.row, states), lambda v: expert_target(self, v))

    def command_action(self, states: FloatArray, commands: FloatArray) -> FloatArray:
        """The expert's own joint-space layer applied to ``commands``."""
        return self._grasper.command_actions(map(self.row, states), commands)

    def close(self) -> None:
        """Release the expert's kinematics client, if one was opened."""
        self._grasper.close()
