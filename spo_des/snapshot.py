"""``spo-des snapshot``: a PNG of a task's initial scene from PyBullet's CPU renderer.

ER_TINY_RENDERER runs in DIRECT mode without a display or OpenGL, so the images can
be made on a headless machine or in CI. The task bodies are primitive shapes without
visual shapes of their own (the renderer draws their collision shapes in white), so
the snapshot colours them first, in this World only.
"""

from __future__ import annotations

import argparse
import logging
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pybullet as pb
from numpy.typing import NDArray

from spo_des.robot import World, make_task

LOG = logging.getLogger(__name__)
CONTROL_DT_S = 0.02
PHYSICS_SUBSTEPS = 5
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


def render_task(task_name: str, seed: int, width: int, height: int) -> NDArray[np.uint8]:
    """The initial scene of ``task_name`` for ``seed`` (reset from ``default_rng(seed)``)."""
    task = make_task(task_name)
    world = World(task, control_dt_s=CONTROL_DT_S, physics_substeps=PHYSICS_SUBSTEPS, visual=True)
    try:
        world.reset(np.random.default_rng(seed))
        colour_objects(world)
        return render_world(world, CAMERAS.get(task_name, DEFAULT_CAMERA), width, height)
    finally:
        world.close()
        task.close()


def write_png(image: NDArray[np.uint8], out: Path) -> None:
    """Write ``image`` as an optimised PNG (temporary name, then rename)."""
    from PIL import Image

    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(out.name + ".tmp")
    Image.fromarray(image).save(tmp, format="PNG", optimize=True)
    tmp.replace(out)


def snapshot_command(args: argparse.Namespace) -> int:
    """CLI entry: render ``args.task`` at ``args.seed`` to ``args.out``; 2 on a bad task."""
    from spo_des.robot import TASKS

    if args.task not in TASKS:
        LOG.error("unknown task %r: expected one of %s", args.task, sorted(TASKS))
        return 2
    if args.width <= 0 or args.height <= 0:
        LOG.error("image size must be positive, got %dx%d", args.width, args.height)
        return 2
    image = render_task(args.task, args.seed, args.width, args.height)
    write_png(image, Path(args.out))
    LOG.info("wrote %s (%dx%d)", args.out, args.width, args.height)
    return 0
