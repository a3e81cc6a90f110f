"""Training the world model for a chunk, not one step: a loss unrolled through K ticks.

The cloud rolls the world model out autoregressively for up to K_max ticks, so a
one-step fit's small bias compounds: the model is fed its own slightly wrong states.
Here the model is unrolled from the recorded state ``s_0`` through the recorded
actions ``a_0..a_{K-1}`` of a window of ``K`` consecutive ticks of one episode,
``ŝ_{k+1} = ŝ_k + Δ(ŝ_k, a_k)``, and the loss is a robust function of the tube's own
measure, averaged over the window::

    L = (1/K) Σ_k  log(1 + e_k²),   e_k² = Σ_i w_i (ŝ_k,i − s_k,i)²   (mean over the batch)

``w`` is the ε-tube's diagonal W, so e_k is the error the verifier compares with ε at
every step of the chunk. ``log(1 + e²)`` behaves like e² inside the tube and grows only
logarithmically outside it: the errors are heavy-tailed (a window through a contact or
an impact is off by e ≈ 10-100 however good the model), and a plain mean of e² spent
the training on those (measured on insert_onto_square_peg after 4 epochs: the share of
10-step rollouts inside ε = 1 rose from 0.004 to 0.19 with ``log(1 + e²)``, while the
plain e² loss did not improve on its first epoch; docs/learned_models.md).

Gradients flow through the whole unroll (backpropagation through time): the model
learns to correct the drift its own predictions cause. Training starts from the
one-step fit (its normalisation and weights), which makes the unrolled loss well
conditioned from the first batch.
"""

from __future__ import annotations

import copy
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import torch

from spo_des.models.protocols import BoolArray, FloatArray
from spo_des.models.runtime.mlp import NormalisedMLP
from spo_des.models.training.demonstrations import Demonstrations
from spo_des.models.training.fit import deterministic_torch

IntArray = np.ndarray


@dataclass(frozen=True)
class MultiStepConfig:
    """Unrolled fine-tuning; ``windows_per_epoch`` keeps an epoch's cost fixed."""

    seed: int = 0
    horizon: int = 10
    batch_size: int = 128
    learning_rate: float = 1e-4
    weight_decay: float = 1e-6
    max_epochs: int = 12
    patience: int = 3
    windows_per_epoch: int = 6000
    validation_windows: int = 1500
    #: Gradient-norm clip: one window through a contact can give a gradient many
    #: times the typical one through ten chained steps.
    grad_clip: float = 1.0


@dataclass
class MultiStepResult:
    model: NormalisedMLP
    train_loss: list[float] = field(default_factory=list)
    validation_loss: list[float] = field(default_factory=list)
    best_epoch: int = -1  # -1: no epoch beat the one-step fit it started from
    initial_validation_loss: float = float("nan")


def window_starts(demos: Demonstrations, rows: BoolArray, horizon: int) -> IntArray:
    """Rows ``r`` whose next ``horizon`` transitions are consecutive ticks of one episode."""
    n = demos.rows
    ok = rows.copy()
    ok[max(0, n - horizon + 1) :] = False
    for k in range(1, horizon):
        same = np.zeros(n, dtype=bool)
        same[: n - k] = (demos.episode[k:] == demos.episode[:-k]) & (
            demos.tick[k:] == demos.tick[:-k] + k
        )
        ok &= same
    return np.flatnonzero(ok)


def gather_windows(
    demos: Demonstrations, starts: IntArray, horizon: int
) -> tuple[torch.Tensor, torch.Tensor]:
    """States ``[B, K+1, d_s]`` (the start, then each next state) and actions ``[B, K, d_a]``."""
    index = starts[:, None] + np.arange(horizon)[None, :]
    states = np.concatenate([demos.state[starts][:, None, :], demos.next_state[index]], axis=1)
    return torch.from_numpy(states), torch.from_numpy(demos.action[index])


class TorchStep(torch.nn.Module):
    """One world-model step in torch, normalisation included: ``(s, a) → s + Δ``."""

    def __init__(self, model: NormalisedMLP) -> None:
        super().__init__()
        norm = model.normaliser
        self.net = model.net

        def buffer(v: FloatArray) -> torch.Tensor:
            return torch.from_numpy(np.asarray(v, dtype=np.float64))

        self.in_mean, self.in_std = buffer(norm.in_mean), buffer(norm.in_std)
        self.out_mean, self.out_scale = buffer(norm.out_mean), buffer(norm.out_scale)

    def forward(self, state: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        x = (torch.cat([state, action], dim=-1) - self.in_mean) / self.in_std
        z = self.net(x.float()).double()
        return state + z * self.out_scale + self.out_mean


def multistep_loss(
    step: Callable[[torch.Tensor, torch.Tensor], torch.Tensor],
    states: torch.Tensor,
    actions: torch.Tensor,
    weights: torch.Tensor,
) -> torch.Tensor:
    """``(1/K) Σ_k mean_b log(1 + Σ_i w_i (ŝ_k − s_k)²)`` for the unroll through ``actions``."""
    predicted = states[:, 0]
    total = torch.zeros((), dtype=torch.float64)
    horizon = actions.shape[1]
    for k in range(horizon):
        predicted = step(predicted, actions[:, k])
        squared = ((predicted - states[:, k + 1]) ** 2 * weights).sum(dim=1)
        total = total + torch.log1p(squared).mean()
    return total / horizon


def fit_multistep(
    init: NormalisedMLP,
    demos: Demonstrations,
    train: BoolArray,
    validation: BoolArray,
    weights: FloatArray,
    config: MultiStepConfig,
    on_epoch: Callable[[int, float, float], None] | None = None,
    window_weight: FloatArray | None = None,
) -> MultiStepResult:
    """Fine-tune ``init`` (a one-step fit) on unrolled windows; best validation epoch kept.

    ``window_weight[r]`` (optional) makes a training window starting at row r that much
    likelier to be drawn into an epoch (drawn without replacement); validation is not
    weighted, so the stopping rule still reads the plain loss."""
    w = torch.from_numpy(np.asarray(weights, dtype=np.float64))
    train_starts = window_starts(demos, train, config.horizon)
    rng = np.random.Generator(np.random.PCG64(config.seed))
    val_starts = window_starts(demos, validation, config.horizon)
    val_starts = np.sort(rng.permutation(val_starts)[: config.validation_windows])
    val_states, val_actions = gather_windows(demos, val_starts, config.horizon)
    with deterministic_torch(config.seed):
        step = TorchStep(NormalisedMLP(init.spec, copy.deepcopy(init.net), init.normaliser))
        optimiser = torch.optim.AdamW(
            step.net.parameters(), lr=config.learning_rate, weight_decay=config.weight_decay
        )
        result = MultiStepResult(init)
        with torch.no_grad():  # the one-step fit is the bar an epoch must beat
            best_loss = float(multistep_loss(step, val_states, val_actions, w))
        result.initial_validation_loss = best_loss
        best = {k: v.clone() for k, v in step.net.state_dict().items()}
        for epoch in range(config.max_epochs):
            chosen = _draw(rng, train_starts, config.windows_per_epoch, window_weight)
            train_loss = _epoch(step, optimiser, demos, chosen, w, config)
            with torch.no_grad():
                val_loss = float(multistep_loss(step, val_states, val_actions, w))
            result.train_loss.append(train_loss)
            result.validation_loss.append(val_loss)
            if on_epoch:
                on_epoch(epoch, train_loss, val_loss)
            if val_loss < best_loss:
                result.best_epoch, best_loss = epoch, val_loss
                best = {k: v.clone() for k, v in step.net.state_dict().items()}
            elif epoch - result.best_epoch >= config.patience:
                break
        step.net.load_state_dict(best)
    result.model = NormalisedMLP(init.spec, step.net, init.normaliser)
    return result


def _draw(
    rng: np.random.Generator, starts: IntArray, count: int, weight: FloatArray | None
) -> IntArray:
    """An epoch's windows: a shuffle's first ``count``, or a weighted draw of as many."""
    if weight is None:
        return rng.permutation(starts)[:count]
    p = np.asarray(weight, dtype=np.float64)[starts]
    return rng.choice(starts, min(count, starts.size), replace=False, p=p / p.sum())


def _epoch(
    step: TorchStep,
    optimiser: torch.optim.Optimizer,
    demos: Demonstrations,
    starts: IntArray,
    weights: torch.Tensor,
    config: MultiStepConfig,
) -> float:
    step.net.train()
    total = 0.0
    for begin in range(0, len(starts), config.batch_size):
        batch = starts[begin : begin + config.batch_size]
        states, actions = gather_windows(demos, batch, config.horizon)
        optimiser.zero_grad()
        loss = multistep_loss(step, states, actions, weights)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(step.net.parameters(), config.grad_clip)
        optimiser.step()
        total += loss.item() * len(batch)
    step.net.eval()
    return total / max(1, len(starts))
