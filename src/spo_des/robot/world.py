"""The PyBullet world: a Franka Panda on a plane plus one task's objects.

One DIRECT client per ``World`` (never GUI, never the default client), so that the
edge robot and the cloud's replica never share physics. ``step`` is the only place
where physics is stepped; the low-level servo (joint velocity motors, finger position
motors) is a PyBullet motor, so it is solved in every substep of every step.
"""

from __future__ import annotations

import functools
import itertools
import os
import tempfile
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, TypeVar

import numpy as np

from spo_des.core.constants import CONTACT_ERP, N_ARM_JOINTS, SOLVER_ITERATIONS
from spo_des.models.protocols import FloatArray
from spo_des.robot import panda
from spo_des.robot.bullet import data_path, pb
from spo_des.robot.geometry import IDENTITY, canonical
from spo_des.robot.rest import RestThresholds, at_rest
from spo_des.robot.task import Task

R = TypeVar("R")

GRAVITY_M_S2 = 9.81
_ARM_VEL_LIMIT = panda.ARM_VEL_LIMIT.tolist()


@dataclass(frozen=True)
class Dynamics:
    """Edge-vs-cloud mismatch, applied to the task objects (lateral friction, mass)."""

    friction_scale: float = 1.0
    mass_scale: float = 1.0


#: The edge's own dynamics: what a replica uses unless told of a mismatch.
NO_MISMATCH = Dynamics()


@dataclass(frozen=True)
class WorldSnapshot:
    """A world's complete simulator state at one tick (design.md §4.10).

    ``bullet`` is Bullet's own serialisation of the client (``saveBullet``): every body's
    and joint's position and velocity and the contact manifolds with their impulses. The
    rest is what the world keeps beside Bullet: the motors' commands, the hold's anchor.
    A snapshot does not carry dynamics: a world restored from it keeps its own mass and
    friction.
    """

    state: FloatArray  # the true state vector at that tick
    bullet: bytes
    gripper_cmd: float
    commanded: tuple[list[float], float] | None
    anchor: list[float] | None


#: Names for the files a snapshot passes through: PyBullet reads a .bullet file by name,
#: and never twice the same name (with file caching off, a name is read afresh anyway).
_SNAPSHOT_NAMES = itertools.count()


def _bullet_file() -> str:
    return os.path.join(
        tempfile.gettempdir(), f"spo-des-{os.getpid()}-{next(_SNAPSHOT_NAMES)}.bullet"
    )


def hold_action(task: Task, state: FloatArray) -> FloatArray:
    """The ``zero_velocity`` SafeStop: arm still, gripper keeps its commanded state."""
    gripper = state[task.components()["gripper_cmd"]]
    return np.concatenate([np.zeros(N_ARM_JOINTS), gripper])


def _servo_command(action: FloatArray) -> tuple[list[float], float]:
    """The arm joint velocities (clipped to the limits) and gripper sign ``action`` commands."""
    velocities = [
        min(max(v, -limit), limit)  # np.clip's result, without its per-call cost
        for v, limit in zip(action[:N_ARM_JOINTS].tolist(), _ARM_VEL_LIMIT, strict=True)
    ]
    gripper = float(action[N_ARM_JOINTS])
    return velocities, panda.GRIPPER_OPEN if gripper > 0 else panda.GRIPPER_CLOSED


def _changes_world(method: Callable[..., R]) -> Callable[..., R]:
    """Mark a World method that changes the simulation: the kept state copy is stale
    before it runs and after it returns (a task hook inside may read the state), and
    the world is no longer as it was built (``make_fresh``)."""

    @functools.wraps(method)
    def wrapper(self: World, *args: Any, **kwargs: Any) -> R:
        self._state = None
        self._peak_n = self._evaluation = None
        self._pristine = False
        self._settled = False  # only ``step`` leaves the world as a tick left it
        try:
            return method(self, *args, **kwargs)
        finally:
            self._state = None

    return wrapper


class World:
    """A simulated robot cell; the state vector is everything that determines its future.

    The finger coupling that the URDF declares as a mimic joint (ignored by PyBullet)
    is realised by a ``JOINT_GEAR`` constraint between the two fingers (ratio −1) and,
    on top, the same position target and force limit for both finger motors, so a
    block is squeezed from both sides with equal force.
    """

    def __init__(
        self,
        task: Task,
        *,
        control_dt_s: float,
        physics_substeps: int,
        solver_iterations: int = SOLVER_ITERATIONS,
        contact_erp: float = CONTACT_ERP,
        dynamics: Dynamics = NO_MISMATCH,
        visual: bool = False,
    ) -> None:
        self.task = task
        self.visual = visual
        self.d_s = task.d_s
        self.d_a = task.d_a
        self.physics_substeps = physics_substeps
        self.solver_iterations = solver_iterations
        self.contact_erp = contact_erp
        self.physics_steps = 0
        self.physics_skipped = 0  # substeps of quiescent holds not stepped (hold_at_rest)
        self.rebuilds = 0  # scenes built again by make_fresh
        self.dynamics = dynamics
        self._control_dt_s = control_dt_s
        self.client = pb.connect(pb.DIRECT)
        self._build()

    def _build(self) -> None:
        """Load the scene into this world's (empty) client and take the clean snapshot."""
        cid = self.client
        pb.setAdditionalSearchPath(data_path(), physicsClientId=cid)
        pb.setGravity(0.0, 0.0, -GRAVITY_M_S2, physicsClientId=cid)
        pb.setTimeStep(self._control_dt_s / self.physics_substeps, physicsClientId=cid)
        # File caching off: a snapshot's file is read afresh each time, never by name
        # from a cache that would return the first snapshot ever read under it.
        pb.setPhysicsEngineParameter(
            deterministicOverlappingPairs=1,
            enableFileCaching=0,
            numSolverIterations=self.solver_iterations,
            contactERP=self.contact_erp,
            physicsClientId=cid,
        )
        # A world that is never drawn skips the URDFs' visual meshes: the Panda then
        # loads in about a fifth of the time, and physics never reads them.
        flags = 0 if self.visual else pb.URDF_IGNORE_VISUAL_SHAPES
        self.plane = pb.loadURDF("plane.urdf", flags=flags, physicsClientId=cid)
        self.robot = pb.loadURDF(
            "franka_panda/panda.urdf", useFixedBase=True, flags=flags, physicsClientId=cid
        )
        self._couple_fingers()
        self.objects: dict[str, int] = {}
        self.gripper_cmd = panda.GRIPPER_OPEN
        self._finger_target: float | None = None  # what the finger motors were last given
        self._commanded: tuple[list[float], float] | None = None  # the arm and gripper command
        self._anchor: list[float] | None = None  # where a position hold holds the arm
        self._settled = False  # the last change to the world was a ``step``
        self._state: FloatArray | None = None
        # What is read off the world and kept until it changes (a quiescent hold does not)
        self._peak_n: float | None = None
        self._evaluation: tuple[bool, int] | None = None
        task = self.task
        task.build_scene(self)
        self._comp = task.components()
        self._movable = tuple(o.name for o in task.objects if o.movable)
        self._names = tuple(o.name for o in task.objects)
        #: (body, pose slice, velocity slice or None) per task object, in state order.
        self._bodies = tuple(
            (
                self.objects[name],
                self._comp[f"{name}.pose"],
                self._comp[f"{name}.vel"] if name in self._movable else None,
            )
            for name in self._names
        )
        self._movable_bodies = frozenset(body for body, _, vel in self._bodies if vel is not None)
        self._body_vels = tuple(vel for _, _, vel in self._bodies if vel is not None)
        self._set_robot(np.asarray(panda.HOME_Q), np.zeros(N_ARM_JOINTS), panda.GRIPPER_OPEN)
        # Every reset and set_state starts from this snapshot, so no contact cache or
        # solver warm start survives from an earlier query within an episode.
        self._clean = pb.saveState(physicsClientId=cid)
        self._pristine = True  # nothing has been stepped since the scene was built

    def make_fresh(self) -> None:
        """Rebuild the scene in an emptied client, unless nothing changed it since it was built.

        The clean snapshot does not reach everything Bullet keeps between steps (the
        broadphase's pair history and tree, per-pair collision algorithms of compound
        shapes, the solver's warm start of the robot's motors), and on the contact-rich
        groceries scene an episode run after another on the same world drifted in the
        last digits and then by whole ticks. ``resetSimulation`` empties the client, so
        a rebuilt world is the one a fresh process would build (docs/design.md
        §4.7).
        """
        if self._pristine:
            return
        pb.resetSimulation(physicsClientId=self.client)
        self._build()
        self.rebuilds += 1

    def _couple_fingers(self) -> None:
        """Gear the two fingers together (ratio −1 in PyBullet's sign convention)."""
        gear = pb.createConstraint(
            self.robot,
            panda.FINGER_JOINTS[0],
            self.robot,
            panda.FINGER_JOINTS[1],
            jointType=pb.JOINT_GEAR,
            jointAxis=[1, 0, 0],
            parentFramePosition=[0, 0, 0],
            childFramePosition=[0, 0, 0],
            physicsClientId=self.client,
        )
        pb.changeConstraint(
            gear,
            gearRatio=-1,
            erp=0.1,
            maxForce=panda.FINGER_COUPLING_FORCE_N,
            physicsClientId=self.client,
        )

    def add_object(self, name: str, body: int) -> None:
        """Register a task body under ``name`` and apply the dynamics mismatch to it."""
        info = pb.getDynamicsInfo(body, -1, physicsClientId=self.client)
        mass, friction = info[0], info[1]
        pb.changeDynamics(
            body,
            -1,
            mass=mass * self.dynamics.mass_scale,
            lateralFriction=friction * self.dynamics.friction_scale,
            linearDamping=0.0,  # no air drag: a free body keeps impulse/mass exactly
            physicsClientId=self.client,
        )
        self.objects[name] = body

    @_changes_world
    def reset(self, rng: np.random.Generator) -> None:
        """Home the arm, open the gripper and let the task place its objects from ``rng``."""
        self._restore_clean()
        self._set_robot(np.asarray(panda.HOME_Q), np.zeros(N_ARM_JOINTS), panda.GRIPPER_OPEN)
        self.task.init_episode(self, rng)

    @_changes_world
    def restore_clean(self) -> None:
        """Forget every contact history: a reused world then behaves as a fresh one."""
        self._restore_clean()

    def _restore_snapshot(self) -> None:
        """The clean snapshot's bodies and motors; the finger target kept is stale."""
        pb.restoreState(self._clean, physicsClientId=self.client)
        self._finger_target = None
        self._commanded = None
        self._anchor = None

    def _restore_clean(self) -> None:
        """Back to the clean snapshot, with no contact manifold of a task object left.

        restoreState does not reach the collision algorithms that Bullet keeps per
        overlapping pair, and those of compound shapes (a ring of four boxes resting
        on the table) carry contact points from step to step, so without this a
        reused world would start an episode differently from a fresh one.
        Re-registering each task body with the broadphase (what
        setCollisionFilterGroupMask does; PyBullet's default filters) drops its pairs.
        ``set_state`` drops them too (design.md §4.3).
        """
        self._restore_snapshot()
        self._drop_pairs()

    def _drop_pairs(self) -> None:
        """Forget every contact pair of a task body (re-registered with the broadphase)."""
        cid = self.client
        for name, body in self.objects.items():
            group, mask = (1, -1) if name in self._movable else (2, -3)
            pb.setCollisionFilterGroupMask(body, -1, group, mask, physicsClientId=cid)

    @_changes_world
    def place(self, name: str, pose: Sequence[float]) -> None:
        """Put object ``name`` at ``pose`` (x, y, z, qx, qy, qz, qw), at rest."""
        body = self.objects[name]
        cid = self.client
        pb.resetBasePositionAndOrientation(body, pose[:3], pose[3:7], physicsClientId=cid)
        pb.resetBaseVelocity(body, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], physicsClientId=cid)

    def state(self) -> FloatArray:
        """The true state vector (float64, ``d_s``), in the task's layout.

        Read once per change: the edge asks for it to observe, to build a hold and to
        evaluate, and every method that changes the world forgets the copy kept.
        """
        if self._state is None:
            self._state = self._read_state()
        return self._state.copy()

    def _read_state(self) -> FloatArray:
        cid = self.client
        joints = pb.getJointStates(self.robot, panda.ALL_JOINTS, physicsClientId=cid)
        link = pb.getLinkState(
            self.robot, panda.EE_LINK, computeForwardKinematics=1, physicsClientId=cid
        )
        q = [j[0] for j in joints]
        dq = [j[1] for j in joints]
        ee_q = canonical(link[5], panda.EE_DOWN_QUAT)
        parts: list[float] = [
            *q[:N_ARM_JOINTS],
            *dq[:N_ARM_JOINTS],
            *q[N_ARM_JOINTS:],
            *dq[N_ARM_JOINTS:],
            *link[4],
            *ee_q,
            self.gripper_cmd,
        ]
        for body, _, vel in self._bodies:
            pos, orn = pb.getBasePositionAndOrientation(body, physicsClientId=cid)
            parts += pos
            parts += canonical(orn, IDENTITY)
            if vel is not None:
                lin, ang = pb.getBaseVelocity(body, physicsClientId=cid)
                parts += lin
                parts += ang
        return np.array(parts, dtype=np.float64)

    @_changes_world
    def set_state(self, state: FloatArray) -> None:
        """Set every body from ``state``; the end-effector pose follows from the joints.

        The motor command becomes the hold action of ``state``, so a ``step`` without
        an ``apply`` is also a pure function of the state. So are the contacts: every
        pair of a task body starts with no contact history (``_restore_clean``). A world
        set this way keeps none of what it simulated before, whatever it was asked last:
        a replica whose compound shapes kept the contact points of an earlier query
        pressed a held block with forces of a grasp long gone, and spun it at 0.18 rad/s
        in one tick (design.md §4.3).
        """
        c = self._comp
        cid = self.client
        # PyBullet reads a list of floats several times faster than a numpy array.
        values = state.tolist()
        self._restore_clean()
        q = values[c["joint_pos"]] + values[c["fingers"]]
        dq = values[c["joint_vel"]] + values[c["finger_vel"]]
        self._reset_joints(q, dq)
        for body, pose_slice, vel_slice in self._bodies:
            pose = values[pose_slice]
            pb.resetBasePositionAndOrientation(body, pose[:3], pose[3:], physicsClientId=cid)
            if vel_slice is not None:
                vel = values[vel_slice]
                pb.resetBaseVelocity(body, vel[:3], vel[3:], physicsClientId=cid)
        self._command([0.0] * N_ARM_JOINTS, values[c["gripper_cmd"].start])  # hold_action

    def snapshot(self) -> WorldSnapshot:
        """This world's complete simulator state now (design.md §4.10)."""
        path = _bullet_file()
        try:
            pb.saveBullet(path, physicsClientId=self.client)
            with open(path, "rb") as file:
                bullet = file.read()
        finally:
            if os.path.exists(path):
                os.remove(path)
        anchor = None if self._anchor is None else list(self._anchor)
        return WorldSnapshot(self.state(), bullet, self.gripper_cmd, self._commanded, anchor)

    @_changes_world
    def _restore_bullet(self, bullet: bytes) -> None:
        path = _bullet_file()
        try:
            with open(path, "wb") as file:
                file.write(bullet)
            pb.restoreState(fileName=path, physicsClientId=self.client)
        finally:
            os.remove(path)

    def restore(self, snapshot: WorldSnapshot) -> None:
        """Become the world ``snapshot`` was taken of, with this world's own dynamics.

        Bodies, joints, contacts and their impulses come from Bullet's serialisation, the
        motor commands and the hold's anchor from the snapshot; the finger motors are
        given their target again on the next command. The world then continues from the
        snapshot's state as its own last step had left it (``continues_from``).

        Bullet puts each saved contact manifold back into the pair of this world whose
        bodies have the same broadphase ids, so the two worlds must have registered their
        bodies alike: both built the same scene and dropped its pairs once, at the
        episode's start, and this one has not been ``set_state`` since (which drops them
        again, under new ids). A compound shape's children share one pair of ids, so
        Bullet gives them all one saved manifold: on the ring and the cans the restored
        world is close, not exact (design.md §4.10).
        """
        self._restore_bullet(snapshot.bullet)
        self._finger_target = None
        self.gripper_cmd = snapshot.gripper_cmd
        self._commanded = snapshot.commanded
        self._anchor = None if snapshot.anchor is None else list(snapshot.anchor)
        self._state = snapshot.state.copy()
        self._settled = True

    def continues_from(self, state: FloatArray) -> bool:
        """Whether the world is exactly at ``state`` as its own last ``step`` left it.

        Then a model may step on from here instead of setting ``state`` again: the
        contacts, the solver's warm start and the motors are the simulation's own, as
        they would be in the real world one tick on (design.md §4.3).
        """
        return self._settled and self._state is not None and np.array_equal(self._state, state)

    def _reset_joints(self, q: Sequence[float], dq: Sequence[float]) -> None:
        """Every joint of ``panda.ALL_JOINTS`` to its position and velocity.

        One resetJointState per joint, not one resetJointStatesMultiDof: the joints end
        in the same state either way, but the arm passes through other intermediate
        poses on the way, which changes the broadphase's pair history, and with it how
        the groceries' resting cans (compound shapes) jitter in later ticks.
        """
        for joint, pos, vel in zip(panda.ALL_JOINTS, q, dq, strict=True):
            pb.resetJointState(self.robot, joint, pos, vel, physicsClientId=self.client)

    @_changes_world
    def apply(self, action: FloatArray) -> None:
        """Command the servo for the next ``step``: arm joint velocities, gripper open/close."""
        self._command(*_servo_command(action))

    def _command(self, velocities: list[float], gripper: float) -> None:
        """Arm joint velocities (already within the limits) and the gripper's sign.

        All-zero velocities are a hold: the arm is held by position at the pose where
        the hold began (``_hold``); any other command ends the hold.
        """
        cid = self.client
        if any(velocities):
            self._anchor = None
            pb.setJointMotorControlArray(
                self.robot,
                panda.ARM_JOINTS,
                pb.VELOCITY_CONTROL,
                targetVelocities=velocities,
                forces=panda.ARM_FORCE_LIMIT,
                physicsClientId=cid,
            )
        else:
            self._hold()
        self.gripper_cmd = panda.GRIPPER_OPEN if gripper > 0 else panda.GRIPPER_CLOSED
        self._commanded = (velocities, self.gripper_cmd)
        target = panda.FINGER_OPEN_M if self.gripper_cmd > 0 else panda.FINGER_CLOSED_M
        if target == self._finger_target:
            return  # the finger motors already hold this target (forgotten on restoreState)
        self._finger_target = target
        for joint in panda.FINGER_JOINTS:
            pb.setJointMotorControl2(
                self.robot,
                joint,
                pb.POSITION_CONTROL,
                targetPosition=target,
                force=panda.GRIP_FORCE_N,
                maxVelocity=panda.FINGER_VEL_LIMIT,
                physicsClientId=cid,
            )

    def _hold(self) -> None:
        """Hold the arm joints at the pose where the hold began (design.md §3.7).

        A real arm told to hold keeps its pose against gravity; PyBullet's velocity
        motors, solved as soft constraints, let it creep without end. The first held
        command takes the joints' positions as the target; later ones keep it, so the
        arm comes back to it after an overshoot or a push.
        """
        cid = self.client
        if self._anchor is None:
            joints = pb.getJointStates(self.robot, panda.ARM_JOINTS, physicsClientId=cid)
            self._anchor = [joint[0] for joint in joints]
        pb.setJointMotorControlArray(
            self.robot,
            panda.ARM_JOINTS,
            pb.POSITION_CONTROL,
            targetPositions=self._anchor,
            targetVelocities=[0.0] * N_ARM_JOINTS,
            forces=panda.ARM_FORCE_LIMIT,
            positionGains=[panda.HOLD_POSITION_GAIN] * N_ARM_JOINTS,
            velocityGains=[panda.HOLD_VELOCITY_GAIN] * N_ARM_JOINTS,
            physicsClientId=cid,
        )

    def _set_robot(self, q: FloatArray, dq: FloatArray, gripper_cmd: float) -> None:
        """Arm at ``q``/``dq``, fingers at the gripper command's target, servo holding."""
        finger = panda.FINGER_OPEN_M if gripper_cmd > 0 else panda.FINGER_CLOSED_M
        self._reset_joints([*q, finger, finger], [*dq, 0.0, 0.0])
        self._command([0.0] * N_ARM_JOINTS, gripper_cmd)

    @_changes_world
    def step(self) -> None:
        """Advance one control tick: exactly ``physics_substeps`` stepSimulation calls."""
        for _ in range(self.physics_substeps):
            pb.stepSimulation(physicsClientId=self.client)
        self.physics_steps += self.physics_substeps
        self._settled = True

    def hold_at_rest(self, action: FloatArray, rest: RestThresholds) -> bool:
        """Carry the tick over unstepped if the world is quiescent under ``action``.

        Quiescent (design.md §4.9): the last change to the world was a tick's ``step``
        (no push, reset or set_state since), ``action`` is exactly the servo command
        already given, and every speed of the state that step left is below ``rest``.
        Then the state, the contacts and Bullet's own caches stay exactly as they are,
        and True is returned; otherwise nothing is done (the caller applies and steps).
        """
        if not self._settled or _servo_command(action) != self._commanded:
            return False
        if self._state is None:
            self._state = self._read_state()
        c = self._comp
        values = self._state.tolist()
        if not at_rest(values, c["joint_vel"], c["finger_vel"], self._body_vels, rest):
            return False
        self.physics_skipped += self.physics_substeps
        return True

    def peak_contact_force_n(self) -> float:
        """Largest normal force (N) between the robot or a held object and the scene.

        Read from the contact points of the last substep (PyBullet getContactPoints).

        A movable object touching a finger counts as held; its grip contacts are not the
        scene's, but its contacts with the table or other objects are. The edge samples
        it after every step, so a peak inside a tick's earlier substeps is not seen.
        """
        if self._peak_n is None:
            self._peak_n = self._read_peak_contact_force_n()
        return self._peak_n

    def touches_object(self) -> bool:
        """Whether any part of the robot touches a movable object after the last step
        (PyBullet getContactPoints): a grasp, a push, a finger brushing an item."""
        cid = self.client
        return any(
            point[2] in self._movable_bodies
            for point in pb.getContactPoints(bodyA=self.robot, physicsClientId=cid)
        )

    def _read_peak_contact_force_n(self) -> float:
        cid = self.client
        held = {
            point[2]
            for point in pb.getContactPoints(bodyA=self.robot, physicsClientId=cid)
            if point[3] in panda.FINGER_JOINTS and point[2] in self._movable_bodies
        }
        ours = {self.robot, *held}
        peak = 0.0
        for body in ours:
            for point in pb.getContactPoints(bodyA=body, physicsClientId=cid):
                if point[2] not in ours:
                    peak = max(peak, float(point[9]))
        return peak

    @_changes_world
    def push(self, target: str, impulse_ns: Sequence[float]) -> None:
        """Instantaneous impulse (N·s): the target's velocity changes by impulse/mass.

        ``'arm'`` pushes the end-effector, taken as a body of ``panda.EE_MASS_KG``; its
        velocity change is mapped onto the joints through the Jacobian pseudo-inverse
        (the servo then fights it back, as a real arm's controller would).
        """
        impulse = np.asarray(impulse_ns, dtype=np.float64)
        cid = self.client
        if target == "arm":
            joints = pb.getJointStates(self.robot, panda.ALL_JOINTS, physicsClientId=cid)
            q = [j[0] for j in joints]
            dq = np.array([j[1] for j in joints])
            jac = panda.jacobian(cid, self.robot, q)[:3]
            dq[:N_ARM_JOINTS] += np.linalg.pinv(jac) @ (impulse / panda.EE_MASS_KG)
            self._reset_joints(q, dq.tolist())
            return
        if target not in self._movable:
            raise ValueError(f"push target {target!r}: expected 'arm' or one of {self._movable}")
        body = self.objects[target]
        mass = pb.getDynamicsInfo(body, -1, physicsClientId=cid)[0]
        lin, ang = pb.getBaseVelocity(body, physicsClientId=cid)
        pb.resetBaseVelocity(body, np.asarray(lin) + impulse / mass, ang, physicsClientId=cid)

    def evaluate(self) -> tuple[bool, int]:
        """(success, sub-goals done) on the true state."""
        if self._evaluation is None:
            self._evaluation = self.task.evaluate(self.state())
        return self._evaluation

    def close(self) -> None:
        """Disconnect the PyBullet client (idempotent)."""
        if self.client >= 0:
            pb.disconnect(physicsClientId=self.client)
            self.client = -1
