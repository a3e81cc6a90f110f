"""Offline calibration of the ε-tube's weights from the expert's own trajectories.

The verifier's error is ``e = sqrt(Σ_i w_i (s_i − ŝ_i)²)`` with ``w_i = 1/max(var_i, floor_i)``
(design.md §3.4): each component is measured in units of how much it moves in ordinary
operation. The variance is taken over every state the expert visits at zero delay on
``episodes`` seeded scenes, so it mixes motion within an episode and randomisation
across episodes.

The floor exists because some components hardly move in that data — a static base's
pose varies only between episodes and never within one, the block's velocity is zero
most of the time, and a cube resting on the table jitters at the 1e-6 level — and an
inverse variance of nearly nothing would turn solver noise into a miss. The task's
default floor (``Task.variance_floor``) is one physical resolution per component group:
1 cm (1e-4 m²) for positions and quaternion components, 0.1 m/s or rad/s (1e-2) for
velocities, 3 mm (1e-5 m²) for finger positions and 0.03 m/s for their speed (1e-3),
and 0.25 for the ±1 gripper command (its variance over a pick-and-place is about 1, so a
flipped command alone costs e ≈ 2). Below the floor a deviation counts as noise-level;
above it the data's own spread rules. See ``StackBlocks.epsilon_default`` for the ε that
goes with these weights.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from spo_des.core.constants import CONTACT_ERP, SOLVER_ITERATIONS
from spo_des.models.protocols import FloatArray
from spo_des.robot import World, make_task


@dataclass(frozen=True)
class Calibration:
    """Per-component variance of the visited states, the floor used, and ``W``'s diagonal."""

    variance: FloatArray
    floor: FloatArray | float
    weights: FloatArray


def collect_expert_states(world: World, *, episodes: int, seed: int, max_ticks: int) -> FloatArray:
    """Every state the expert visits on ``episodes`` scenes seeded from ``seed``."""
    task = world.task
    visited: list[FloatArray] = []
    for child in np.random.SeedSequence(seed).spawn(episodes):
        world.reset(np.random.Generator(np.random.PCG64(child)))
        for _ in range(max_ticks):
            state = world.state()
            visited.append(state)
            if world.task.evaluate(state)[0]:
                break
            world.apply(task.expert(state[None, :])[0])
            world.step()
    return np.asarray(visited)


def calibrate(
    task_name: str,
    *,
    control_dt_s: float,
    physics_substeps: int,
    episodes: int,
    seed: int,
    variance_floor: float | None,
    max_ticks: int = 600,
    solver_iterations: int = SOLVER_ITERATIONS,
    contact_erp: float = CONTACT_ERP,
) -> Calibration:
    """Tube weights from the expert at zero delay; deterministic for a seed.

    ``variance_floor=None`` takes the task's per-component floor; a number replaces it
    with one floor for every component.
    """
    task = make_task(task_name)
    world = World(task, control_dt_s=control_dt_s, physics_substeps=physics_substeps,
                  solver_iterations=solver_iterations, contact_erp=contact_erp)  # fmt: skip
    try:
        states = collect_expert_states(world, episodes=episodes, seed=seed, max_ticks=max_ticks)
    finally:
        world.close()
        task.close()
    variance = states.var(axis=0)
    floor: FloatArray | float = (
        task.variance_floor_vector() if variance_floor is None else float(variance_floor)
    )
    weights = 1.0 / np.maximum(variance, floor)
    return Calibration(variance=variance, floor=floor, weights=weights)
