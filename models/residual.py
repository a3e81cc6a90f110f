"""The residual ε-tube: ``W`` from the spread of the cloud model's own prediction error.

The state tube (``calibration.py``) whitens each component by how far it moves over whole
expert runs, so one unit of ``e`` on a grocery item is about ten centimetres. Here each
component is whitened by the spread of ``s_obs − ŝ_k``, the very difference the verifier
computes, measured on nominal rollouts: zero delay, the expert's actions, the cloud's
replica predicting chunks of ``horizon`` steps, the edge world built with the scenario's
own dynamics mismatch and executing with its actuation and sensor noise, and no pushes.
Under that tube ``e²`` is, if the residuals were Gaussian and independent, a χ² variable,
which is what gives ``epsilon_base: auto`` its meaning (``auto_epsilon``).

The floor is the state tube's floor scaled by ``RESIDUAL_FLOOR_SCALE``: 1 mm for positions
and quaternion components, 1 cm/s for velocities. A drift-free oracle reproduces the
edge to the solver's warm start (1e-6), and without a floor that noise would be a miss.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.stats import chi2

from spo_des.cloud import rollout
from spo_des.drift import Drift
from spo_des.messages import Request
from spo_des.models.oracle import ExpertPolicy, OracleWorldModel
from spo_des.models.protocols import FloatArray, Policy, WorldModel
from spo_des.robot import Dynamics, World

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
    """Residuals ``[n, horizon − 1, d_s]`` (steps 1 … K−1 of each chunk) and ``W``."""

    residuals: FloatArray
    variance: FloatArray
    floor: FloatArray | float
    weights: FloatArray

    @property
    def effective_components(self) -> float:
        """``E[e²]`` under the tube: 1 per unfloored component, var/floor for the rest."""
        return float(np.sum(self.variance * self.weights))

    def errors(self) -> FloatArray:
        """The nominal ``e`` of every residual under this tube's own weights."""
        flat = self.residuals.reshape(-1, self.residuals.shape[-1])
        return np.asarray(np.sqrt((flat * flat) @ self.weights))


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
) -> FloatArray:
    """``s_obs − ŝ_k`` for k = 1 … horizon−1 of back-to-back chunks; seeded, deterministic.

    ``policy`` drives both the chunks and the edge (the expert by default; a learned
    model's tube is measured on its own policy's actions, as the cloud will send them).
    """
    policy = policy if policy is not None else ExpertPolicy(world.task)
    chunks: list[FloatArray] = []
    for child in np.random.SeedSequence(seed).spawn(episodes):
        init, noise = (np.random.Generator(np.random.PCG64(s)) for s in child.spawn(2))
        world.reset(init)
        begin = getattr(model, "begin_episode", None)
        if begin is not None:
            begin()
        edge = Drift(noise, actuation_noise_rad_s=drift.actuation_noise_rad_s,
                     sensor_std=drift.sensor_std)  # fmt: skip
        ticks = 0
        while ticks < max_ticks and not world.evaluate()[0]:
            chunks.append(_one_chunk(world, model, policy, edge, horizon))
            ticks += horizon
    return np.asarray(chunks)


def _one_chunk(
    world: World, model: WorldModel, policy: Policy, edge: Drift, horizon: int
) -> FloatArray:
    """Request a chunk from the current observation, execute it, and return its residuals."""
    observation = edge.observe(world.state())
    request = Request(0, 0, observation, horizon, False, True)
    states, actions = rollout(policy, model, _no_hold, request, predict_last=False)
    residuals = []
    for k in range(horizon):
        if k > 0:
            residuals.append(edge.observe(world.state()) - states[k])
        world.apply(edge.actuate(actions[k]))
        world.step()
    return np.asarray(residuals)


def _no_hold(state: FloatArray) -> FloatArray:
    raise AssertionError("calibration chunks never start from a hold")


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
) -> ResidualCalibration:
    """The residual tube of the oracle, or of a learned ``checkpoint``'s two models;
    ``variance_floor`` (one number) replaces the floor."""
    from spo_des.models.learned import load_learned
    from spo_des.robot import make_task

    task = make_task(task_name)
    world = World(task, control_dt_s=control_dt_s, physics_substeps=physics_substeps,
                  dynamics=drift.dynamics)  # fmt: skip
    policy: Policy | None = None
    model: WorldModel
    if checkpoint is None:
        model = OracleWorldModel(task, control_dt_s=control_dt_s,
                                 physics_substeps=physics_substeps)  # fmt: skip
    else:
        policy, model = load_learned(checkpoint, task, control_dt_s)
    try:
        residuals = collect_residuals(world, model, drift, episodes=episodes, seed=seed,
                                      horizon=horizon, max_ticks=max_ticks,
                                      policy=policy)  # fmt: skip
        floor: FloatArray | float = (
            task.variance_floor_vector() * RESIDUAL_FLOOR_SCALE
            if variance_floor is None
            else float(variance_floor)
        )
    finally:
        close = getattr(model, "close", None)
        if close is not None:
            close()
        world.close()
        task.close()
    variance, weights = residual_weights(residuals, floor)
    return ResidualCalibration(residuals, variance, floor, weights)


def nominal_drift(scenario: object) -> NominalDrift:
    """The scenario's edge dynamics and noise (its ``drift:`` section, pushes left out)."""
    from spo_des.drift import scenario_sensor_std
    from spo_des.robot import make_task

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
