"""What every grasping task shares: an expert that decides a gripper target from the state.

Each task keeps its own geometry and its own ``expert_target`` (where the gripper goes
next, read off one state row, in its ``*_expert`` module); the rest of the expert is
the same for all of them and lives here: the ``TopDownGrasper`` that turns the target
into an action, the Cartesian command the learned policies train on
(``Task.expert_command``), the joint-space layer (``Task.command_action``) and the
kinematics client's release. The success tests share the grip test (``grips``), and
an expert that moves one item onto one goal reads both off the state as a
``GraspScene``.
"""

from __future__ import annotations

from abc import abstractmethod
from typing import ClassVar, NamedTuple

from spo_des.models.protocols import FloatArray
from spo_des.robot import panda
from spo_des.robot.control import CartesianGains, Target, TopDownGrasper
from spo_des.robot.geometry import distance_xy, from_euler, wrap_quarter_turn, yaw_of
from spo_des.robot.task import Row, Task

#: An object counts as between the pads when its centre is this close to the grasp
#: point horizontally (m).
BETWEEN_XY_M = 0.015
#: The pads squeeze an object when their gap is within this much under its width and
#: ``SQUEEZE_OVER_M`` over it (m).
SQUEEZE_UNDER_M = 0.01
SQUEEZE_OVER_M = 0.004


class GraspingTask(Task):
    """A task whose expert is a gripper target (``expert_target``) and the shared grasper."""

    #: The grasper's gains; None: ``CartesianGains()``'s defaults.
    gains: ClassVar[CartesianGains | None] = None
    #: Closing starts within this height of the item's centre (m).
    grasp_tol_z_m: ClassVar[float]
    #: Open means the pads this much wider than the item (m).
    release_gap_m: ClassVar[float]

    def __init__(self) -> None:
        self._grasper = TopDownGrasper(self.gains)

    @abstractmethod
    def expert_target(self, v: Row) -> Target:
        """Where the gripper goes next (position, heading, command) from the state row ``v``."""

    def expert(self, states: FloatArray) -> FloatArray:
        """The scripted expert: its phase is read off each state (no memory)."""
        return self._grasper.act(map(self.row, states), self.expert_target)

    def expert_command(self, states: FloatArray) -> FloatArray:
        """The expert's twist and gripper command (``Task.expert_command``)."""
        return self._grasper.commands(map(self.row, states), self.expert_target)

    def command_action(self, states: FloatArray, commands: FloatArray) -> FloatArray:
        """The expert's own joint-space layer applied to ``commands``."""
        return self._grasper.command_actions(map(self.row, states), commands)

    def close(self) -> None:
        """Release the expert's kinematics client, if one was opened."""
        self._grasper.close()

    def grips(self, v: Row, pose: list[float], width_m: float, reach_z_m: float) -> bool:
        """The fingers are commanded closed and squeeze the object at ``pose`` between the
        pads: its centre within ``BETWEEN_XY_M`` of the grasp point horizontally and
        ``reach_z_m`` vertically, the pads' gap just under to just over ``width_m``."""
        ee = v["ee_pose"]
        between = distance_xy(pose, ee) < BETWEEN_XY_M and abs(pose[2] - ee[2]) < reach_z_m
        gap = self.pad_gap(v)
        squeezing = width_m - SQUEEZE_UNDER_M < gap < width_m + SQUEEZE_OVER_M
        return between and squeezing and self.gripper_closed(v)

    def pick(
        self,
        sc: GraspScene,
        hover_m: float,
        align_tol_m: float,
        yaw_tol_rad: float,
        *,
        closing: float,
        width_m: float,
    ) -> Target:
        """The item not held: hover over it, open, line up, descend, close around it.

        Aligned (within ``align_tol_m`` and ``yaw_tol_rad``, modulo 90°) and level with
        it (``grasp_tol_z_m``), the gripper closes; once closing it keeps squeezing while
        within ``closing`` alignment tolerances, so that the grasp does not chatter when
        the item shifts under the pads. Far off and below ``hover_m`` over the item it
        rises first, so that the open fingers never sweep through it; it descends only
        with its pads ``release_gap_m`` wider than the item's ``width_m``.
        """
        turn = wrap_quarter_turn(sc.item_yaw - sc.ee_yaw)
        yaw = sc.ee_yaw + turn
        xy_err = distance_xy(sc.item, sc.ee)
        hover_z = sc.item[2] + hover_m
        aligned = xy_err < align_tol_m and abs(turn) < yaw_tol_rad
        closing_now = sc.closed and xy_err < closing * align_tol_m
        level = abs(sc.ee[2] - sc.item[2]) < self.grasp_tol_z_m
        if (aligned or closing_now) and level:
            return sc.item, yaw, panda.GRIPPER_CLOSED
        if xy_err > 2 * align_tol_m and sc.ee[2] < hover_z - 0.02:
            return [sc.ee[0], sc.ee[1], hover_z], yaw, panda.GRIPPER_OPEN
        if aligned and sc.gap > width_m + self.release_gap_m:
            return sc.item, yaw, panda.GRIPPER_OPEN
        return [sc.item[0], sc.item[1], hover_z], yaw, panda.GRIPPER_OPEN

    @staticmethod
    def upright_pose(xy: FloatArray, z: float, yaw: float) -> list[float]:
        """An upright pose at ``xy``, height ``z``, heading ``yaw`` (a scene placement)."""
        return [float(xy[0]), float(xy[1]), z, *from_euler(0.0, 0.0, float(yaw))]


class GraspScene(NamedTuple):
    """What an expert's phases read off one state row, computed once per call: where the
    gripper, the item it moves and the item's goal are (position, heading), the pads'
    gap and whether the gripper is commanded closed."""

    ee: list[float]
    item: list[float]
    goal: list[float]
    ee_yaw: float
    item_yaw: float
    goal_yaw: float
    gap: float
    closed: bool

    @classmethod
    def of(cls, task: Task, v: Row, item: str, goal: str) -> GraspScene:
        """The scene of the state row ``v``, with the objects named ``item`` and ``goal``."""
        ee, moved, target = v["ee_pose"], v[f"{item}.pose"], v[f"{goal}.pose"]
        return cls(
            ee=ee[:3],
            item=moved[:3],
            goal=target[:3],
            ee_yaw=yaw_of(ee[3:]),
            item_yaw=yaw_of(moved[3:]),
            goal_yaw=yaw_of(target[3:]),
            gap=task.pad_gap(v),
            closed=task.gripper_closed(v),
        )
