"""Pictures of a World from PyBullet's CPU renderer: per-task orbit cameras and colours.

ER_TINY_RENDERER runs in DIRECT mode without a display or OpenGL, so images can be
made on a headless machine or in CI. The task bodies are primitive shapes without
visual shapes of their own (the renderer draws their collision shapes in white), so
``colour_objects`` colours them first, in one World only. Used by the gym env's
``render`` and by ``spo-des snapshot`` (``spo_des.tools.snapshot``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from spo_des.robot.bullet import pb

if TYPE_CHECKING:
    from spo_des.robot.world import World

NEAR_M, FAR_M = 0.05, 5.0

#: Distinct, printable colours given to a task's objects in state order.
PALETTE: tuple[tuple[float, float, float, float], ...] = (
    (0.85, 0.25, 0.20, 1.0),
    (0.20, 0.45, 0.80, 1.0),
    (0.95, 0.75, 0.20, 1.0),
    (0.30, 0.65, 0.35, 1.0),
    (0.55, 0.35, 0.70, 1.0),
    (0.95, 0.55, 0.15, 1.0),
    (0.45, 0.30, 0.20, 1.0),
    (0.85, 0.85, 0.80, 1.0),
)


@dataclass(frozen=True)
class Camera:
    """An orbit camera: looks at ``target_m`` from ``distance_m`` at yaw/pitch (degrees)."""

    target_m: tuple[float, float, float]
    distance_m: float
    yaw_deg: float
    pitch_deg: float
    fov_deg: float = 45.0


DEFAULT_CAMERA = Camera((0.5, 0.0, 0.05), 0.9, 60.0, -40.0)
CAMERAS: dict[str, Camera] = {
    "stack_blocks": Camera((0.5, 0.0, 0.12), 0.95, -120.0, -35.0),
    "insert_onto_square_peg": Camera((0.52, 0.0, 0.12), 0.9, -120.0, -38.0),
    "put_groceries_in_cupboard": Camera((0.5, 0.0, 0.08), 1.2, -120.0, -40.0),
}


def colour_objects(world: World) -> None:
    """Give each task object a palette colour (visual only: physics is unchanged)."""
    for i, body in enumerate(world.objects.values()):
        rgba = PALETTE[i % len(PALETTE)]
        pb.changeVisualShape(body, -1, rgbaColor=list(rgba), physicsClientId=world.client)


def render_world(world: World, camera: Camera, width: int, height: int) -> NDArray[np.uint8]:
    """RGB image ``[height, width, 3]`` of the world as it is now."""
    view = pb.computeViewMatrixFromYawPitchRoll(
        cameraTargetPosition=list(camera.target_m),
        distance=camera.distance_m,
        yaw=camera.yaw_deg,
        pitch=camera.pitch_deg,
        roll=0.0,
        upAxisIndex=2,
    )
    proj = pb.computeProjectionMatrixFOV(camera.fov_deg, width / height, NEAR_M, FAR_M)
    _, _, rgba, _, _ = pb.getCameraImage(
        width,
        height,
        view,
        proj,
        renderer=pb.ER_TINY_RENDERER,
        physicsClientId=world.client,
    )
    pixels = np.asarray(rgba, dtype=np.uint8).reshape(height, width, 4)
    return np.ascontiguousarray(pixels[:, :, :3])
