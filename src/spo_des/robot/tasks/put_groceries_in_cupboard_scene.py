"""The PutGroceriesInCupboard scene: the items, the cupboard and the table layout.

Geometry only (shapes, slots, the random row); the task class owns the state, the
success test and the expert.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np

from spo_des.models.protocols import FloatArray
from spo_des.robot.bullet import pb


@dataclass(frozen=True)
class Grocery:
    """One item: a box (half extents x, y, z) or an upright can (r, r, h/2).

    Its local x is the narrow side the gripper closes across.
    """

    name: str
    shape: Literal["box", "can"]
    half_extents_m: tuple[float, float, float]
    mass_kg: float


GROCERIES: tuple[Grocery, ...] = (
    Grocery("crackers", "box", (0.025, 0.045, 0.06), 0.15),
    Grocery("chocolate_jello", "box", (0.02, 0.03, 0.0175), 0.06),
    Grocery("strawberry_jello", "box", (0.02, 0.03, 0.0175), 0.06),
    Grocery("soup", "can", (0.0275, 0.0275, 0.0375), 0.15),
    Grocery("spam", "box", (0.0225, 0.04, 0.0275), 0.15),
    Grocery("mustard", "can", (0.024, 0.024, 0.05), 0.10),
    Grocery("sugar", "box", (0.02, 0.04, 0.05), 0.12),
)
ITEM_FRICTION = 0.8


@dataclass(frozen=True)
class Cupboard:
    """Inner volume x ∈ [0, depth] (front to back), |y| ≤ width/2, z ∈ [0, height].

    The body's origin is the middle of the open front at table level.
    """

    inner_width_m: float = 0.70
    inner_depth_m: float = 0.20
    height_m: float = 0.28
    wall_m: float = 0.015
    shelf_top_m: float = 0.10
    #: Slots sit this far behind the front edge: the hand reaches 10.5 cm either
    #: way along its finger axis, which points front to back at the shelf.
    slot_x_m: float = 0.055
    slot_gap_m: float = 0.03

    def contains(self, rel: Sequence[float]) -> bool:
        """``rel`` (a point in the cupboard's frame, 3 values) inside the inner volume."""
        x, y, z = rel
        return (
            0.0 <= x <= self.inner_depth_m
            and abs(y) <= self.inner_width_m / 2
            and 0.0 < z < self.height_m
        )

    def slots(self, half_lengths_m: list[float]) -> FloatArray:
        """``[n, 2]`` slot centres side by side across the shelf, ``slot_gap_m`` apart."""
        widths = 2 * np.asarray(half_lengths_m)
        total = widths.sum() + self.slot_gap_m * (len(widths) - 1)
        if total > self.inner_width_m:
            raise ValueError(f"items need {total:.3f} m of shelf, the cupboard has less")
        left = np.cumsum(np.concatenate([[0.0], widths[:-1] + self.slot_gap_m]))
        y = left + widths / 2 - total / 2
        return np.column_stack([np.full(len(widths), self.slot_x_m), y])

    def boxes(self) -> list[tuple[list[float], list[float]]]:
        """(half extents, centre) of the side walls, back wall and shelf board."""
        w, d, h, t = self.inner_width_m, self.inner_depth_m, self.height_m, self.wall_m
        side = [(d + t) / 2, t / 2, h / 2]
        return [
            (side, [(d + t) / 2, w / 2 + t / 2, h / 2]),
            (side, [(d + t) / 2, -w / 2 - t / 2, h / 2]),
            ([t / 2, w / 2, h / 2], [d + t / 2, 0.0, h / 2]),
            ([d / 2, w / 2, t / 2], [d / 2, 0.0, self.shelf_top_m - t / 2]),
        ]


def build_grocery(item: Grocery, cid: int) -> int:
    """A dynamic primitive body for ``item``."""
    hx, hy, hz = item.half_extents_m
    if item.shape == "box":
        shape = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=[hx, hy, hz], physicsClientId=cid)
    else:
        # An octagonal "can": the union of four bars of the octagon's side width,
        # turned 0°, 45°, 90° and 135° (each bar's corners are octagon vertices). A
        # true cylinder (or a convex mesh) gets its contacts from GJK, whose persistent
        # manifold carries history that the state vector cannot, so neither a reset
        # nor the cloud's replica would reproduce it; boxes' contacts are rebuilt
        # every step.
        bar = [hx, hx * np.tan(np.pi / 8), hz]
        turns = [pb.getQuaternionFromEuler([0.0, 0.0, k * np.pi / 4]) for k in range(4)]
        shape = pb.createCollisionShapeArray(
            [pb.GEOM_BOX] * 4,
            halfExtents=[bar] * 4,
            collisionFramePositions=[[0.0, 0.0, 0.0]] * 4,
            collisionFrameOrientations=[list(q) for q in turns],
            physicsClientId=cid,
        )
    body = int(pb.createMultiBody(item.mass_kg, shape, physicsClientId=cid))
    pb.changeDynamics(body, -1, lateralFriction=ITEM_FRICTION, physicsClientId=cid)
    return body


def build_cupboard(cupboard: Cupboard, cid: int) -> int:
    """The cupboard as one static body of four boxes."""
    boxes = cupboard.boxes()
    shape = pb.createCollisionShapeArray(
        [pb.GEOM_BOX] * len(boxes),
        halfExtents=[half for half, _ in boxes],
        collisionFramePositions=[centre for _, centre in boxes],
        physicsClientId=cid,
    )
    return int(pb.createMultiBody(0.0, shape, physicsClientId=cid))


def row_layout(
    rng: np.random.Generator,
    *,
    row_x_m: float,
    jitter_m: float,
    half_length_m: float,
    yaw_jitter_rad: float,
    min_gap_m: float,
) -> list[tuple[float, float, float]]:
    """(x, y, yaw) per item in ``GROCERIES`` order: a shuffled row with random gaps."""
    n = len(GROCERIES)
    order = rng.permutation(n)
    yaws = rng.uniform(-yaw_jitter_rad, yaw_jitter_rad, size=n)
    xs = row_x_m + rng.uniform(-jitter_m, jitter_m, size=n)
    hx = np.array([g.half_extents_m[0] for g in GROCERIES])
    hy = np.array([g.half_extents_m[1] for g in GROCERIES])
    # Half the footprint's extent along the row (y) once the item is turned by its yaw.
    extent = np.abs(np.cos(yaws)) * hy + np.abs(np.sin(yaws)) * hx
    slack = 2 * half_length_m - 2 * extent.sum() - (n - 1) * min_gap_m
    if slack < 0:
        raise ValueError("the row is too short for the items and their minimum gaps")
    spare = rng.dirichlet(np.ones(n + 1)) * slack
    out: list[tuple[float, float, float]] = [(0.0, 0.0, 0.0)] * n
    y = -half_length_m + spare[0]
    for k, i in enumerate(order):
        y += extent[i]
        out[i] = (float(xs[i]), float(y), float(yaws[i]))
        y += extent[i] + min_gap_m + spare[k + 1]
    return out
