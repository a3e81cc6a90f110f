"""The residual ε-tube: ``W`` from the spread of the cloud model's own prediction error.

The state tube (``calibration.py``) whitens each component by how far it moves over whole
expert runs, so one unit of ``e`` on a grocery item is about ten centimetres. Here each
component is whitened by the spread of ``s_obs − ŝ_k``, the very difference the verifier
computes, measured on nominal rollouts: zero delay, the expert's actions, the cloud's
replica predicting chunks of ``horizon`` steps, the edge world built with the scenario's
own dynamics mismatch and executing with its actuation and sensor noise, and no pushes.
Under that tube ``e²`` is, if the residuals were Gaussian and independent, a χ² variable,
which is what gives ``epsilon_base: auto`` its meaning (``auto_epsilon``).

A share of the calibration chunks starts from a hold, as at run time a chunk requested on
an empty or flushed cache does (design.md §3.5, §3.10): the cloud's rollout begins with
SafeStop, while the edge holds for a drawn number of ticks (the round trip it waits out)
before the chunk's first entry is checked (``hold_starts.py``). Their residuals get their
own ``W`` per position in the chunk (``hold_weights``, scaled to the nominal ε by
``hold_rows``); they are not pooled with the nominal ones.

The floor is the state tube's floor scaled by ``RESIDUAL_FLOOR_SCALE``: 1 mm for positions
and quaternion components, 1 cm/s for velocities. A drift-free oracle reproduces the
edge to the solver's warm start (1e-6), and without a floor that noise would be a miss.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.stats import chi2

from spo_des.core.constants import CONTACT_ERP, SOLVER_ITERATIONS
from spo_des.core.messages import Request
from spo_des.models.calibration.hold_starts import (
    HoldStarts,
    held_ticks,
    hold_start_weights,
    one_hold_chunk,
)
from spo_des.models.protocols import (
    FloatArray,
    Policy,
    WorldModel,
    begin_episode,
    close_model,
)
from spo_des.models.runtime.oracle import ExpertPolicy, OracleWorldModel
from spo_des.robot import Dynamics, World
from spo_des.robot.physics import PhysicsConfig
from spo_des.sim.cloud import rollout
from spo_des.sim.drift import Drift

#: Residual floors are the state floors times this (a tenth of their standard deviation).
RESIDUAL_FLOOR_SCALE = 1e-2


@dataclass(frozen=True)
class NominalDrift:
    """The scenario's own nominal perturbations, the only ones calibration rollouts see."""

    dynamics: Dynamics
    actuation_noise_rad_s: float
    sensor_std: FloatArray


@dataclass(frozen=True)
class ResidualCalibration:
    """Residuals ``[n, horizon − 1, d_s]`` (steps 1 … K−1 of each chunk) and ``W``.

    ``hold_residuals`` ``[m, horizon, d_s]`` are the checks k = 0 … K−1 of the chunks that
    started from a hold, ``hold_variance`` and ``hold_weights`` ``[horizon, d_s]`` their
    spread and ``W`` per position in the chunk (all ``None`` when none did).
    """

    residuals: FloatArray
    variance: FloatArray
    floor: FloatArray | float
    weights: FloatArray
    hold_residuals: FloatArray | None = None
    hold_variance: FloatArray | None = None
    hold_weights: FloatArray | None = None

    @property
    def effective_components(self) -> float:
        """``E[e²]`` under the tube: 1 per unfloored component, var/floor for the rest."""
        return float(np.sum(self.variance * self.weights))

    def errors(self) -> FloatArray:
        """The nominal ``e`` of every residual under this tube's own weights."""
        flat = self.residuals.reshape(-1, self.residuals.shape[-1])
        return np.asarray(np.sqrt((flat * flat) @ self.weights))

    def epsilon(self, rule: str, alpha: float) -> float:
        """ε of ``calibration.epsilon_rule`` from the nominal checks."""
        if rule == "conformal":
            return conformal_epsilon(self.errors(), alpha)
        return auto_epsilon(alpha, self.effective_components)

    def hold_epsilons(self, rule: str, alpha: float) -> FloatArray:
        """The same rule's ε of each position's checks after a hold, each under its own row."""
        if self.hold_residuals is None or self.hold_variance is None or self.hold_weights is None:
            raise ValueError("no calibration chunk started from a hold")
        out = []
        for k in range(self.hold_weights.shape[0]):
            row, at_k = self.hold_weights[k], self.hold_residuals[:, k]
            if rule == "conformal":
                out.append(conformal_epsilon(np.sqrt((at_k * at_k) @ row), alpha))
            else:
                out.append(auto_epsilon(alpha, float(np.sum(self.hold_variance[k] * row))))
        return np.asarray(out)

    def hold_rows(self, rule: str, alpha: float) -> FloatArray | None:
        """``TubeWeights.after_hold``: each position's ``W`` scaled by (ε/ε_k)², with ε and
        ε_k the rule's nominal and hold-start ε, so that one ``epsilon_base`` leaves the
        same nominal share outside the tube at every check, and never above the nominal
        ``W``: a check after a hold is never held to a tighter tube (design.md §3.10)."""
        if self.hold_weights is None:
            return None
        hold_epsilons = self.hold_epsilons(rule, alpha)
        # A position whose checks after a hold all had e = 0 (the oracle's replica starts
        # its rollout from the edge's own held state) has ε_k = 0: no scale is too large
        # there, and its row is the cap, the nominal W.
        exact = hold_epsilons <= 0.0
        scale = (self.epsilon(rule, alpha) / np.where(exact, 1.0, hold_epsilons)) ** 2
        rows = np.minimum(self.hold_weights * scale[:, None], self.weights)
        return np.asarray(np.where(exact[:, None], self.weights, rows))


def auto_epsilon(alpha: float, components: float) -> float:
    """``sqrt(χ²_{d, 1−α})``: a nominal Gaussian residual leaves the tube with chance α."""
    return float(np.sqrt(chi2.ppf(1.0 - alpha, components)))


def conformal_epsilon(errors: FloatArray, alpha: float) -> float:
    """The split-conformal (1−α) quantile of nominal ``e``: the ⌈(n+1)(1−α)⌉-th smallest
    of the n calibration errors (the largest when that rank passes n). It makes no
    assumption on their distribution: a fresh nominal error exceeds it with chance at
    most α if it is exchangeable with the calibration ones."""
    ordered = np.sort(np.asarray(errors, dtype=np.float64).ravel())
    if ordered.size == 0:
        raise ValueError("conformal ε needs at least one calibration error")
    rank = int(np.ceil((ordered.size + 1) * (1.0 - alpha)))
    return float(ordered[min(rank, ordered.size) - 1])


def collect_residuals(
    world: World,
    model: WorldModel,
    drift: NominalDrift,
    *,
    episodes: int,
    seed: int,
    horizon: int,
    max_ticks: int,
    policy: Policy | None = None,
    holds: HoldStarts | None = None,
) -> tuple[FloatArray, FloatArray]:
    """``s_obs − ŝ_k`` of back-to-back chunks; seeded, deterministic.

    Returns the residuals at k = 1 … horizon−1 of the chunks that did not start from a
    hold ``[n, horizon − 1, d_s]`` (at k = 0 the chunk's state is the observation itself)
    and those at k = 0 … horizon−1 of the chunks that did ``[m, horizon, d_s]`` (none
    without ``holds``). ``policy`` drives both the chunks and the edge (the expert
    by default; a learned model's tube is measured on its own policy's actions, as the
    cloud will send them). Which chunks start from a hold, and how long the edge holds,
    is drawn from a third generator of each episode, so the first two (scene and edge
    noise) are those of a calibration without holds.
    """
    policy = policy if policy is not None else ExpertPolicy(world.task)
    hold = None if holds is None else holds.safe_stop(world.task)
    chunks: list[FloatArray] = []
    held_chunks: list[FloatArray] = []
    for child in np.random.SeedSequence(seed).spawn(episodes):
        init, noise, starts = (np.random.Generator(np.random.PCG64(s)) for s in child.spawn(3))
        world.reset(init)
        begin_episode(model)
        edge = Drift(noise, actuation_noise_rad_s=drift.actuation_noise_rad_s,
                     sensor_std=drift.sensor_std)  # fmt: skip
        ticks = 0
        while ticks < max_ticks and not world.evaluate()[0]:
            held = held_ticks(starts, holds)
            if held:
                assert hold is not None
                held_chunks.append(one_hold_chunk(world, model, policy, edge, horizon, hold, held))
            else:
                chunks.append(_one_chunk(world, model, policy, edge, horizon))
            ticks += held + horizon
    d_s = world.task.d_s
    return (np.asarray(chunks).reshape(len(chunks), horizon - 1, d_s),
            np.asarray(held_chunks).reshape(len(held_chunks), horizon, d_s))  # fmt: skip


def _one_chunk(
    world: World, model: WorldModel, policy: Policy, edge: Drift, horizon: int
) -> FloatArray:
    """Request a chunk from the current observation, execute it, and return its residuals."""
    observation = edge.observe(world.state())
    request = Request(0, 0, observation, horizon, False, True)
    states, actions = rollout(policy, model, _NoHold(), request, predict_last=False)
    residuals = []
    for k in range(horizon):
        if k > 0:
            residuals.append(edge.observe(world.state()) - states[k])
        world.apply(edge.actuate(actions[k]))
        world.step()
    return np.asarray(residuals)


class _NoHold:
    """The hold of a nominal calibration chunk, which never starts from one."""

    def __call__(self, state: FloatArray) -> FloatArray:
        raise AssertionError("a nominal calibration chunk never starts from a hold")

    def settled(self, state: FloatArray) -> bool:
        raise AssertionError("a nominal calibration chunk never starts from a hold")


def residual_weights(
    residuals: FloatArray, floor: FloatArray | float
) -> tuple[FloatArray, FloatArray]:
    """Per-component variance of the residuals and ``W = 1/max(var, floor)``."""
    variance = residuals.reshape(-1, residuals.shape[-1]).var(axis=0)
    return variance, 1.0 / np.maximum(variance, floor)


def calibrate_residual(
    task_name: str,
    *,
    control_dt_s: float,
    physics_substeps: int,
    drift: NominalDrift,
    episodes: int,
    seed: int,
    horizon: int,
    variance_floor: float | None,
    max_ticks: int = 600,
    checkpoint: str | None = None,
    holds: HoldStarts | None = None,
    solver_iterations: int = SOLVER_ITERATIONS,
    contact_erp: float = CONTACT_ERP,
) -> ResidualCalibration:
    """The residual tube of the oracle, or of a learned ``checkpoint``'s two models;
    ``variance_floor`` (one number) replaces the floor. With ``holds`` a share of the
    chunks starts from a hold, and their first checks get their own ``hold_weights``."""
    from spo_des.models.runtime.learned import load_learned
    from spo_des.robot import make_task

    task = make_task(task_name)
    physics = PhysicsConfig(physics_substeps, solver_iterations, contact_erp)
    world = World(task, control_dt_s=control_dt_s, dynamics=drift.dynamics,
                  **physics.world_kwargs())  # fmt: skip
    policy: Policy | None = None
    model: WorldModel
    if checkpoint is None:
        model = OracleWorldModel(task, control_dt_s=control_dt_s, **physics.world_kwargs())
    else:
        policy, model = load_learned(checkpoint, task, control_dt_s, physics)
    try:
        residuals, held = collect_residuals(world, model, drift, episodes=episodes,
                                              seed=seed, horizon=horizon, max_ticks=max_ticks,
                                              policy=policy, holds=holds)  # fmt: skip
        floor: FloatArray | float = (
            task.variance_floor_vector() * RESIDUAL_FLOOR_SCALE
            if variance_floor is None
            else float(variance_floor)
        )
    finally:
        close_model(model)
        world.close()
        task.close()
    variance, weights = residual_weights(residuals, floor)
    if len(held) == 0:
        return ResidualCalibration(residuals, variance, floor, weights)
    hold_variance, hold_weights = hold_start_weights(held, floor)
    return ResidualCalibration(residuals, variance, floor, weights, held, hold_variance,
                               hold_weights)  # fmt: skip


def nominal_drift(scenario: object) -> NominalDrift:
    """The scenario's edge dynamics and noise (its ``drift:`` section, pushes left out)."""
    from spo_des.robot import make_task
    from spo_des.sim.drift import scenario_sensor_std

    cfg = scenario.drift  # type: ignore[attr-defined]
    task = make_task(scenario.task)  # type: ignore[attr-defined]
    try:
        sensor_std = scenario_sensor_std(cfg, task)
    finally:
        task.close()
    return NominalDrift(
        Dynamics(friction_scale=cfg.friction_scale, mass_scale=cfg.mass_scale),
        cfg.actuation_noise_rad_s,
        sensor_std,
    )
