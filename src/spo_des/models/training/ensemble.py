"""An ensemble of world models by the existing recipe, and what its spread is worth.

Member 0 is the checkpoint's own world model, exactly as a checkpoint of one model has
it. Members 1 … M−1 are fit by the same recipe (the one-step fit, then the unrolled
loss) on the same data and policy, each from its own seed (its initial weights and
batch order) and on its own draw of the training scenes (``scene_fraction`` of them,
without replacement): the two usual sources of an ensemble's diversity. The
validation scenes are every member's, so early stopping reads the same signal.

The spread's per-component scale (``runtime/ensemble.py``) is calibrated on held-out
rollouts that the measurement does not use: ``calibrate`` takes one set of starts,
``measure`` another. ``measure`` reports whether the spread predicts the realised
error: Spearman's rank correlation between σ and e per step and pooled, over every
start and over those whose true window touches an object (a grasp, a push, an
insertion: near contact), and the coverage of the bound c·σ the strategy uses.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from functools import partial
from typing import Any

import numpy as np
from scipy.stats import spearmanr

from spo_des.models.protocols import FloatArray, Policy
from spo_des.models.runtime.ensemble import EnsembleWorldModel
from spo_des.models.runtime.mlp import NormalisedMLP
from spo_des.models.training.demonstrations import Demonstrations
from spo_des.models.training.fit import FitResult, TrainConfig, fit
from spo_des.models.training.model_card import HORIZON, rollout_states, true_states
from spo_des.models.training.multistep import MultiStepConfig, fit_multistep
from spo_des.models.training.workers import ordered_map
from spo_des.robot import World

#: A member's seeds sit this far apart from the recipe's (member i: seed + i·STRIDE).
SEED_STRIDE = 1000
#: The bound whose coverage the card reports: spo_uncertain's default quantile.
COVERAGE_QUANTILE = 0.95


@dataclass(frozen=True)
class EnsembleConfig:
    """``members = 1``: no ensemble (the checkpoint holds one world model, as before)."""

    members: int = 1
    #: Share of the training scenes each member i ≥ 1 is fit on.
    scene_fraction: float = 0.8
    #: Epoch cap of a member's one-step fit (``None``: the recipe's); its unrolled fit
    #: keeps the recipe's cap. Members start from scratch, so this is their main cost.
    max_epochs: int | None = None


@dataclass
class Member:
    """One extra member: its final network, its scenes and what its fits measured."""

    model: NormalisedMLP
    seed: int
    train_scenes: int
    one_step_epochs: int
    unrolled_best_epoch: int | None


def member_seed(seed: int, index: int) -> int:
    return seed + SEED_STRIDE * index


def member_rows(
    data: Demonstrations, validation: np.ndarray, seed: int, index: int, fraction: float
) -> np.ndarray:
    """Member ``index``'s training rows: a seeded draw of the training scenes."""
    scenes = np.unique(data.episode[~validation])
    rng = np.random.Generator(np.random.PCG64(np.random.SeedSequence([seed, index])))
    count = max(1, round(fraction * scenes.size))
    chosen = np.sort(rng.choice(scenes, count, replace=False))
    return ~validation & np.isin(data.episode, chosen)


def train_members(
    data: Demonstrations,
    validation: np.ndarray,
    weights: FloatArray,
    config: TrainConfig,
    multistep: MultiStepConfig | None,
    ensemble: EnsembleConfig,
    progress: Callable[[int], None] | None = None,
    jobs: int = 1,
) -> list[Member]:
    """Members 1 … M−1 (member 0 is the recipe's own world model), over up to ``jobs``
    worker processes: each member's fit is seeded and single-threaded, so where it ran
    changes none of its weights."""
    fit_one = partial(_member, data, validation, weights, config, multistep, ensemble)
    indices = list(range(1, ensemble.members))
    if jobs > 1 and len(indices) > 1:
        found: list[Member] = ordered_map(fit_one, indices, jobs, progress)
        return found
    members = []
    for index in indices:
        members.append(fit_one(index))
        if progress:
            progress(1)
    return members


def _member(
    data: Demonstrations,
    validation: np.ndarray,
    weights: FloatArray,
    config: TrainConfig,
    multistep: MultiStepConfig | None,
    ensemble: EnsembleConfig,
    index: int,
) -> Member:
    """Member ``index``: the one-step fit on its scenes and seed, then the unrolled loss."""
    inputs = np.concatenate([data.state, data.action], axis=1)
    targets = data.next_state - data.state
    seed = member_seed(config.seed, index)
    rows = member_rows(data, validation, config.seed, index, ensemble.scene_fraction)
    epochs = ensemble.max_epochs or config.max_epochs
    one: FitResult = fit(inputs, targets, rows, validation,
                         replace(config, seed=seed, max_epochs=epochs))  # fmt: skip
    model, best = one.model, None
    if multistep is not None:
        cap = min(multistep.max_epochs, config.max_epochs)
        unrolled = fit_multistep(one.model, data, rows, validation, weights,
                                 replace(multistep, seed=seed, max_epochs=cap))  # fmt: skip
        model, best = unrolled.model, unrolled.best_epoch
    scenes = int(np.unique(data.episode[rows]).size)
    return Member(model, seed, scenes, one.epochs, best)


@dataclass
class Windows:
    """Held-out rollouts: the ensemble's mean, the truth, the members' variance."""

    error: FloatArray  # [H, N, d_s], mean − truth at k = 1 … H
    variance: FloatArray  # [H, N, d_s]
    contact: np.ndarray  # [N], the true window touches an object


def windows(
    policy: Policy, ensemble: EnsembleWorldModel, world: World, starts: FloatArray
) -> Windows:
    """Roll the policy through the ensemble's mean from ``starts``; the true world runs
    the same actions blind (as ``model_card.open_loop_error``), noting any contact."""
    predicted, actions = rollout_states(policy, ensemble, starts, HORIZON)
    contact = np.zeros(starts.shape[0], dtype=bool)
    truth = true_states(world, starts, actions, contact)
    variance = ensemble.variance(starts, actions)
    return Windows((predicted - truth)[1:], variance[1:], contact)


def calibrate(found: Windows) -> FloatArray:
    """``a_i = √(Σ err² / Σ v)`` per component over every window and step; 1 where the
    members never disagree (a static body)."""
    squared = (found.error**2).sum(axis=(0, 1))
    variance = found.variance.sum(axis=(0, 1))
    safe = np.where(variance > 0, variance, 1.0)
    return np.where(variance > 0, np.sqrt(squared / safe), 1.0)


def calibrate_and_measure(
    policy: Policy,
    ensemble: EnsembleWorldModel,
    world: World,
    data: Demonstrations,
    starts: FloatArray,
    rest: np.ndarray,
    weights: FloatArray,
    seed: int,
) -> tuple[int, dict[str, Any]]:
    """Set the ensemble's scale from as many held-out starts as ``starts`` has, drawn from
    the candidate rows ``rest`` (seeded ``[seed, 1]``), then measure it on ``starts``:
    (the calibration's start count, ``measure``'s result)."""
    from spo_des.strategies.uncertain import bound_factor

    rng = np.random.Generator(np.random.PCG64(np.random.SeedSequence([seed, 1])))
    count = min(starts.shape[0], rest.size)
    calibration = data.state[np.sort(rng.choice(rest, count, replace=False))]
    ensemble.scale = calibrate(windows(policy, ensemble, world, calibration))
    factor = bound_factor(COVERAGE_QUANTILE, int(weights.shape[0]))
    return count, measure(windows(policy, ensemble, world, starts), ensemble, weights, factor)


def _rank(sigma: FloatArray, e: FloatArray) -> float | None:
    if sigma.size < 3 or np.ptp(sigma) == 0 or np.ptp(e) == 0:
        return None
    return float(spearmanr(sigma, e).statistic)


def measure(
    found: Windows, ensemble: EnsembleWorldModel, weights: FloatArray, factor: float
) -> dict[str, Any]:
    """How well σ (in the tube of ``weights``) predicts e, on windows not calibrated on."""
    sigma = ensemble.spread_of(found.variance, weights)  # [H, N]
    e = np.sqrt((weights * found.error**2).sum(axis=2))  # [H, N]
    near = found.contact

    def per_step(mask: np.ndarray) -> list[float | None]:
        return [_rank(sigma[k, mask], e[k, mask]) for k in range(HORIZON)]

    return {
        "horizon": list(range(1, HORIZON + 1)),
        "starts": int(e.shape[1]),
        "near_contact_starts": int(near.sum()),
        "spearman_per_step": per_step(np.ones_like(near)),
        "spearman_pooled": _rank(sigma.ravel(), e.ravel()),
        "spearman_near_contact_per_step": per_step(near),
        "spearman_near_contact_pooled": _rank(sigma[:, near].ravel(), e[:, near].ravel()),
        "rms_e_per_step": np.sqrt((e**2).mean(axis=1)).tolist(),
        "rms_sigma_per_step": np.sqrt((sigma**2).mean(axis=1)).tolist(),
        "coverage_quantile": COVERAGE_QUANTILE,
        "coverage_per_step": (e <= factor * sigma).mean(axis=1).tolist(),
    }
