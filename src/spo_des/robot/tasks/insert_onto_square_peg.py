"""InsertOntoSquarePeg, after RLBench's task of the same name."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, ClassVar

import numpy as np

from spo_des.models.protocols import FloatArray
from spo_des.robot.bullet import pb
from spo_des.robot.control import TopDownGrasper
from spo_des.robot.geometry import (
    distance_xy,
    from_euler,
    relative_features,
    wrap_quarter_turn,
    yaw_of,
    z_axis,
)
from spo_des.robot.task import ROBOT_VARIANCE_FLOOR, Row, SceneObject, Task
from spo_des.robot.tasks.insert_onto_square_peg_expert import expert_target

if TYPE_CHECKING:
    from spo_des.robot.world import World

#: The three pegs in state order; ``target_peg`` is the one the ring must go onto.
PEGS = ("target_peg", "other_peg_1", "other_peg_2")


class InsertOntoSquarePeg(Task):
    """Pick up a square ring and slide it down over the one target peg of three.

    Description:
        A square ring (``ring``, 0.08 kg; outer side 2 × ``ring_outer_half_m``, a square
        hole ``peg_clearance_m`` wider than a peg on every side, ``ring_height_m`` tall,
        one body of four box walls) lies on the table. A static base plate
        (``peg_base``) carries three square pegs ``peg_spacing_m`` apart along its long
        axis; ``target_peg`` is the goal, ``other_peg_1``/``other_peg_2`` are
        distractors. The robot grasps the ring across its outside, lifts it above the
        pegs, turns it so its hole lines up with the target peg (modulo 90°), centres
        it over the peg and lowers it.
    Randomizations:
        The base's position in ``base_x_m`` × ``base_y_m`` and yaw in ±``base_yaw_rad``;
        which of the three slots holds the target (uniform); the ring's position in
        ``ring_x_m`` × ``ring_y_m`` and yaw in [−π/4, π/4), rejected until its centre is
        at least ``ring_spacing_m`` outside the base plate's footprint (the open
        fingers must not touch a peg), so nothing interpenetrates.
    Success conditions:
        The ring is level (tilt below ``level_tol_rad``), its bottom is at least
        ``insert_depth_m`` below the target peg's top, and all four "proximity
        sensors" see it: four points just outside the target peg's four faces (at
        the middle of where the ring's wall sits when centred) all lie inside the
        ring's wall, so the ring surrounds the peg on every side. Sub-goals, the
        furthest stage the state shows: 1 grasped (held between closed fingers, or
        off the table), 2 aligned (held, centred within ``aligned_tol_m`` above the
        target peg and turned within ``yaw_tol_rad``, or already around it), 3
        inserted (success).
    """

    name: ClassVar[str] = "insert_onto_square_peg"
    objects: ClassVar[tuple[SceneObject, ...]] = (
        SceneObject("ring", movable=True),
        *(SceneObject(peg, movable=False) for peg in PEGS),
        SceneObject("peg_base", movable=False),
    )
    n_subgoals: ClassVar[int] = 3
    #: The same weights' reasoning as StackBlocks (floors in ``variance_floor``, e a
    #: root-sum of z-scores). The contact phase is tighter here: a 3 mm slip of the
    #: ring in the hand is a ~0.3 z-score on ring.x alone but decides the insertion,
    #: so the tube is kept at the same ε = 1 rather than widened; the ring's pose
    #: floor is 0.5 cm (2.5e-5 m²) instead of 1 cm so that a slip of a clearance
    #: width counts as much as a centimetre does for the cube.
    epsilon_default: ClassVar[float] = 1.0
    variance_floor: ClassVar[dict[str, float]] = {
        **ROBOT_VARIANCE_FLOOR,
        "ring.pose": 2.5e-5,
        "ring.vel": 1e-2,
        **{f"{peg}.pose": 1e-4 for peg in PEGS},
        "peg_base.pose": 1e-4,
    }

    peg_half_m = 0.012
    peg_height_m = 0.06
    peg_spacing_m = 0.10
    peg_base_half_extents_m = (0.15, 0.04, 0.01)
    #: Gap between the peg and the ring's hole on each side.
    peg_clearance_m = 0.003
    ring_wall_m = 0.012
    ring_height_m = 0.025
    ring_mass_kg = 0.08
    friction = 0.8

    base_x_m = (0.52, 0.60)
    base_y_m = (-0.12, 0.12)
    base_yaw_rad = np.pi / 6
    ring_x_m = (0.36, 0.62)
    ring_y_m = (-0.25, 0.25)
    ring_spacing_m = 0.09

    insert_depth_m = 0.02
    level_tol_rad = 0.15
    aligned_tol_m = 0.003
    release_gap_m = 0.01

    hover_m = 0.08
    carry_clearance_m = 0.02
    align_tol_m = 0.0015
    grasp_align_tol_m = 0.005
    yaw_tol_rad = 0.03
    grasp_yaw_tol_rad = 0.05
    grasp_tol_z_m = 0.005
    retreat_m = 0.08

    def __init__(self) -> None:
        self._grasper = TopDownGrasper()

    @property
    def hole_half_m(self) -> float:
        """Half the side of the ring's square hole."""
        return self.peg_half_m + self.peg_clearance_m

    @property
    def ring_outer_half_m(self) -> float:
        """Half the ring's outer side."""
        return self.hole_half_m + self.ring_wall_m

    @property
    def peg_top_m(self) -> float:
        """Height of the pegs' tops above the table."""
        return 2 * self.peg_base_half_extents_m[2] + self.peg_height_m

    def policy_features(self, states: FloatArray) -> FloatArray:
        """ring − gripper and target_peg − ring: offsets, and yaw mod 90° (sin/cos of 4Δyaw)."""
        c = self.components()
        pairs = [(c["ring.pose"], c["ee_pose"]), (c["target_peg.pose"], c["ring.pose"])]
        return relative_features(states, pairs, symmetry=4)

    def build_scene(self, world: World) -> None:
        """The ring as one four-wall body, three static pegs and their static base."""
        cid = world.client
        ring = pb.createMultiBody(self.ring_mass_kg, self._ring_shape(cid), physicsClientId=cid)
        world.add_object("ring", ring)
        peg_half = [self.peg_half_m, self.peg_half_m, self.peg_height_m / 2]
        for peg in PEGS:
            shape = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=peg_half, physicsClientId=cid)
            world.add_object(peg, pb.createMultiBody(0.0, shape, physicsClientId=cid))
        plate = pb.createCollisionShape(
            pb.GEOM_BOX, halfExtents=list(self.peg_base_half_extents_m), physicsClientId=cid
        )
        world.add_object("peg_base", pb.createMultiBody(0.0, plate, physicsClientId=cid))
        for body in world.objects.values():
            pb.changeDynamics(body, -1, lateralFriction=self.friction, physicsClientId=cid)
        self.init_episode(world, np.random.default_rng(0))

    def _ring_shape(self, cid: int) -> int:
        """Four box walls around a square hole, as one compound collision shape."""
        mid = (self.hole_half_m + self.ring_outer_half_m) / 2
        half_w, half_h = self.ring_wall_m / 2, self.ring_height_m / 2
        long_half = self.ring_outer_half_m
        halves = [[half_w, long_half, half_h]] * 2 + [[long_half, half_w, half_h]] * 2
        centres = [[mid, 0, 0], [-mid, 0, 0], [0, mid, 0], [0, -mid, 0]]
        # Walls along x are shortened so that the corners are not counted twice.
        halves[2] = halves[3] = [self.hole_half_m, half_w, half_h]
        return int(
            pb.createCollisionShapeArray(
                [pb.GEOM_BOX] * 4,
                halfExtents=halves,
                collisionFramePositions=centres,
                physicsClientId=cid,
            )
        )

    def init_episode(self, world: World, rng: np.random.Generator) -> None:
        """Base, pegs and ring at random spots (see Randomizations), never overlapping."""
        base_xy = rng.uniform(
            [self.base_x_m[0], self.base_y_m[0]], [self.base_x_m[1], self.base_y_m[1]]
        )
        base_yaw = float(rng.uniform(-self.base_yaw_rad, self.base_yaw_rad))
        target_slot = int(rng.integers(3))
        slots = [target_slot, *(s for s in range(3) if s != target_slot)]
        axis = np.array([np.cos(base_yaw), np.sin(base_yaw)])
        plate_z = self.peg_base_half_extents_m[2]
        world.place("peg_base", self._pose(base_xy, plate_z, base_yaw))
        peg_z = 2 * plate_z + self.peg_height_m / 2
        for peg, slot in zip(PEGS, slots, strict=True):
            xy = base_xy + (slot - 1) * self.peg_spacing_m * axis
            world.place(peg, self._pose(xy, peg_z, base_yaw))
        lo, hi = [self.ring_x_m[0], self.ring_y_m[0]], [self.ring_x_m[1], self.ring_y_m[1]]
        ring_xy = rng.uniform(lo, hi)
        while self._plate_distance(ring_xy, base_xy, base_yaw) < self.ring_spacing_m:
            ring_xy = rng.uniform(lo, hi)
        ring_yaw = float(rng.uniform(-np.pi / 4, np.pi / 4))
        world.place("ring", self._pose(ring_xy, self.ring_height_m / 2, ring_yaw))

    def _plate_distance(self, xy: FloatArray, base_xy: FloatArray, base_yaw: float) -> float:
        """Distance from ``xy`` to the base plate's footprint (0 inside it)."""
        c, s = np.cos(base_yaw), np.sin(base_yaw)
        d = xy - base_xy
        local = np.array([c * d[0] + s * d[1], -s * d[0] + c * d[1]])
        outside = np.maximum(np.abs(local) - np.asarray(self.peg_base_half_extents_m[:2]), 0.0)
        return float(np.linalg.norm(outside))

    @staticmethod
    def _pose(xy: FloatArray, z: float, yaw: float) -> list[float]:
        """Upright pose at ``xy``, height ``z``, heading ``yaw``."""
        return [float(xy[0]), float(xy[1]), z, *from_euler(0.0, 0.0, float(yaw))]

    def held(self, v: Row) -> bool:
        """Fingers closed across the ring's outside, the ring centred between the pads."""
        ring, ee = v["ring.pose"], v["ee_pose"]
        between = distance_xy(ring, ee) < 0.015 and abs(ring[2] - ee[2]) < 0.02
        gap = self.pad_gap(v)
        width = 2 * self.ring_outer_half_m
        squeezing = width - 0.01 < gap < width + 0.004
        return between and squeezing and self.gripper_closed(v)

    def sensors(self, v: Row) -> list[bool]:
        """Four flags: does the ring's wall cover each point beside the target peg's faces?"""
        peg, ring = v["target_peg.pose"], v["ring.pose"]
        r = (self.hole_half_m + self.ring_outer_half_m) / 2
        peg_yaw, ring_yaw = yaw_of(peg[3:]), yaw_of(ring[3:])
        cp, sp = math.cos(peg_yaw), math.sin(peg_yaw)
        cr, sr = math.cos(ring_yaw), math.sin(ring_yaw)
        outer = self.ring_outer_half_m
        out = []
        for lx, ly in ((r, 0.0), (-r, 0.0), (0.0, r), (0.0, -r)):
            # The sensor point in the world, then in the ring's frame.
            dx = peg[0] + cp * lx - sp * ly - ring[0]
            dy = peg[1] + sp * lx + cp * ly - ring[1]
            rx, ry = abs(cr * dx + sr * dy), abs(-sr * dx + cr * dy)
            out.append(rx <= outer and ry <= outer and max(rx, ry) >= self.hole_half_m)
        return out

    def inserted(self, v: Row) -> bool:
        """Level, past the insertion depth, and seen by all four sensors."""
        ring = v["ring.pose"]
        level = z_axis(ring[3:])[2] > math.cos(self.level_tol_rad)
        deep = ring[2] - self.ring_height_m / 2 <= self.peg_top_m - self.insert_depth_m
        return level and deep and all(self.sensors(v))

    def around_target(self, v: Row) -> bool:
        """The ring's bottom below the target's top with the peg inside the hole."""
        bottom = v["ring.pose"][2] - self.ring_height_m / 2
        return bottom < self.peg_top_m and all(self.sensors(v))

    def evaluate(self, state: FloatArray) -> tuple[bool, int]:
        """Success and the furthest sub-goal stage (see the class docstring)."""
        v = self.row(state)
        if self.inserted(v):
            return True, 3
        held = self.held(v)
        ring, peg = v["ring.pose"], v["target_peg.pose"]
        centred = distance_xy(ring, peg) < self.aligned_tol_m
        turn = yaw_of(peg[3:]) - yaw_of(ring[3:])
        square = abs(wrap_quarter_turn(turn)) < self.yaw_tol_rad
        if held and ((centred and square) or self.around_target(v)):
            return False, 2
        lifted = ring[2] - self.ring_height_m / 2 > 0.01
        return False, int(held or lifted)

    def expert(self, states: FloatArray) -> FloatArray:
        """Scripted pick-align-insert whose phase is read off each state (no memory)."""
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
