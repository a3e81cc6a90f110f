"""One module per task; ``TASKS`` maps each task's name to its class."""

from spo_des.robot.task import Task
from spo_des.robot.tasks.stack_blocks import StackBlocks

TASKS: dict[str, type[Task]] = {cls.name: cls for cls in (StackBlocks,)}

__all__ = ["TASKS", "StackBlocks"]
