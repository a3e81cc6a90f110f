"""One module per task; ``TASKS`` maps each task's name to its class."""

from spo_des.robot.task import Task
from spo_des.robot.tasks.insert_onto_square_peg import InsertOntoSquarePeg
from spo_des.robot.tasks.put_groceries_in_cupboard import PutGroceriesInCupboard
from spo_des.robot.tasks.stack_blocks import StackBlocks

TASKS: dict[str, type[Task]] = {
    cls.name: cls for cls in (StackBlocks, InsertOntoSquarePeg, PutGroceriesInCupboard)
}

__all__ = ["TASKS", "InsertOntoSquarePeg", "PutGroceriesInCupboard", "StackBlocks"]
