"""The robot side: the PyBullet world, the task contract and the task registry."""

from spo_des.robot.task import SceneObject, Task
from spo_des.robot.tasks import TASKS
from spo_des.robot.world import NO_MISMATCH, Dynamics, World, hold_action


def make_task(name: str) -> Task:
    """A fresh instance of the task registered as ``name``."""
    if name not in TASKS:
        raise KeyError(f"unknown task {name!r}: expected one of {sorted(TASKS)}")
    return TASKS[name]()


__all__ = [
    "NO_MISMATCH",
    "TASKS",
    "Dynamics",
    "SceneObject",
    "Task",
    "World",
    "hold_action",
    "make_task",
]
