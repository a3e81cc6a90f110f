"""The training recipe: a DAgger-trained policy, then a world model fit for a whole chunk.

1. Behaviour cloning on the noisy expert demonstrations (round 0).
2. ``DaggerConfig.rounds`` rounds: the current policy (β-mixed with the expert) drives
   fresh scenes, the expert labels every visited state, the rows join the data and the
   policy trains on, warm-started, for ``epochs_per_round`` epochs.
3. A last policy fit on everything, with early stopping.
4. The world model on every row (demonstrations and the learner's own rollouts):
   a one-step fit of normalised state changes, then the unrolled multi-step loss
   (``multistep.py``) with the tube's weights.
5. The policy fine-tuned on the final world model's predicted chunk states, labelled by
   the expert (``chunk_dagger.py``, run by ``pipeline.build_checkpoint``).

Which episodes are held out for validation is decided per round and never changes, so
the early-stopping signal of a later round still measures unseen scenes.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc

from spo_des.models.runtime.learned import (
    POLICY_HEADS,
    LearnedPolicy,
    PolicyView,
    command_layer,
    encode_command,
)
from spo_des.models.runtime.mlp import NormalisedMLP
from spo_des.models.training.dagger import DaggerConfig, episode_successes, run_round
from spo_des.models.training.demonstrations import (
    CollectConfig,
    Demonstrations,
    from_table,
    to_table,
)
from spo_des.models.training.fit import FitResult, TrainConfig, fit, split_by_episode
from spo_des.robot import Task, World

log = logging.getLogger(__name__)

#: Every ``VALIDATION_EVERY``-th episode of a DAgger round is held out (20%, as round 0).
VALIDATION_EVERY = 5

#: ``progress(n)``: n more steps done (a fit, or a round's rollouts).
Progress = Callable[[int], None]


@dataclass
class PolicyRun:
    """The final policy, the aggregated data it saw and what each round measured."""

    fit: FitResult
    bc_fit: FitResult
    table: pa.Table
    validation: np.ndarray
    #: What the policy network was trained to output on each row of ``table``.
    targets: np.ndarray
    rounds: list[dict[str, Any]] = field(default_factory=list)
    #: ``chunk_dagger.train_on_chunks``'s rounds, when ``fit`` came from them.
    chunk_rounds: list[dict[str, Any]] = field(default_factory=list)


def policy_targets(task: Task, head: str, demos: Demonstrations) -> np.ndarray:
    """What the policy network is trained to output for each row (``learned.POLICY_HEADS``).

    ``joint``: the expert's clean action (the ``label`` column). ``cartesian``: the
    expert's Cartesian command at the row's state, recomputed from the state (it is a
    pure function of it), of which the label is the joint-space image.
    """
    if head == "joint":
        return demos.label
    return expert_targets(task, head, demos.state)


def expert_targets(task: Task, head: str, states: np.ndarray) -> np.ndarray:
    """The policy network's target at any ``states``, from the expert (a pure function of
    the state): its action for ``joint``, its encoded Cartesian command for ``cartesian``."""
    if head == "joint":
        return task.expert(states)
    if head == "cartesian":
        return encode_command(task.expert_command(states))
    raise ValueError(f"policy head must be one of {POLICY_HEADS}, got {head!r}")


def policy_of(model: NormalisedMLP, task: Task, head: str, view: str) -> LearnedPolicy:
    """The ``Policy`` that drives the world with ``model`` under ``head`` and ``view``."""
    return LearnedPolicy(model, PolicyView(task, view), command_layer(task, head))


def train_policy(
    demo_table: pa.Table,
    world: World,
    collect: CollectConfig,
    dagger: DaggerConfig,
    config: TrainConfig,
    progress: Progress | None = None,
    head: str = "cartesian",
    view: str = "egocentric",
) -> PolicyRun:
    """Round 0 on the demonstrations, then the DAgger rounds, then the last fit.

    ``progress`` is called ``2 * rounds + 2`` times: each fit and each round's rollouts.
    """
    demo_table = _canonical(demo_table)
    demos = from_table(demo_table)
    task = world.task
    inputs_of = PolicyView(task, view)
    train, validation = split_by_episode(demos.episode, config.validation_fraction, config.seed)
    # Fixed-length rounds: early stopping on a validation set that grows each round
    # would make the round length depend on noise in the loss.
    round_config = replace(config, max_epochs=dagger.epochs_per_round, patience=10**6)
    inputs = inputs_of(demos.state)
    targets = [policy_targets(task, head, demos)]
    bc_fit = current = fit(inputs, targets[0], train, validation, config)
    _tick(progress)
    tables, rounds = [demo_table], []
    for i, beta in enumerate(dagger.betas, start=1):
        episodes = run_round(
            world,
            policy_of(current.model, task, head, view),
            collect,
            i,
            beta,
            dagger.episodes_per_round,
        )
        _tick(progress)
        successes = episode_successes(world, episodes)
        first = int(demos.episode.max()) + 1
        tables.append(round_table_of(collect, episodes, i, first))
        targets.append(policy_targets(task, head, from_table(tables[-1])))
        demos = from_table(pa.concat_tables(tables))
        validation = validation_mask(demos, validation)
        inputs = inputs_of(demos.state)
        current = fit(
            inputs,
            np.concatenate(targets),
            ~validation,
            validation,
            round_config,
            init=current.model,
        )
        _tick(progress)
        rounds.append(_round_record(i, beta, episodes, successes, current))
        log.info("dagger round %d (beta %.2f): %d/%d succeeded", i, beta, sum(successes),
                 len(successes))  # fmt: skip
    outputs = np.concatenate(targets)
    final = fit(inputs, outputs, ~validation, validation, config, init=current.model)
    _tick(progress)
    return PolicyRun(final, bc_fit, pa.concat_tables(tables), validation, outputs, rounds)


def _canonical(table: pa.Table) -> pa.Table:
    """The demonstrations with a ``round`` column and the vector types ``to_table`` writes,
    so that the rounds' tables concatenate with them (a file may predate DAgger, and a
    Parquet round trip may rename the list fields)."""
    if "round" not in table.column_names:
        zeros = pa.array(np.zeros(table.num_rows, dtype=np.int32))
        table = table.add_column(table.schema.get_field_index("hold") + 1, "round", zeros)
    fields = [
        pa.field(f.name, pa.list_(pa.float64(), f.type.list_size))
        if pa.types.is_fixed_size_list(f.type)
        else f
        for f in table.schema
    ]
    return table.cast(pa.schema(fields, metadata=table.schema.metadata))


def _tick(progress: Progress | None) -> None:
    if progress:
        progress(1)


def round_table_of(
    collect: CollectConfig, episodes: list[dict[str, Any]], index: int, first: int
) -> pa.Table:
    """A round's rows with episode ids continuing after ``first − 1``."""
    table = to_table(collect, episodes, rounds=[index] * len(episodes))
    shifted = pc.add(table.column("episode"), pa.scalar(first, pa.int32()))
    return table.set_column(table.schema.get_field_index("episode"), "episode", shifted)


def validation_mask(demos: Demonstrations, previous: np.ndarray) -> np.ndarray:
    """The earlier rows keep their split; of a new round every 5th episode is held out."""
    mask = np.zeros(demos.rows, dtype=bool)
    mask[: previous.size] = previous
    new = np.arange(demos.rows) >= previous.size
    mask[new] = _round_held_out(demos.episode[new])
    return mask


def _round_held_out(episodes: np.ndarray) -> np.ndarray:
    """Of one DAgger round's rows (their episode ids), those of every
    ``VALIDATION_EVERY``-th episode, counted from the round's first."""
    if episodes.size == 0:
        return np.zeros(0, dtype=bool)
    return (episodes - episodes[0]) % VALIDATION_EVERY == VALIDATION_EVERY - 1


def held_out_rows(demos: Demonstrations, config: TrainConfig) -> np.ndarray:
    """The held-out rows ``train_policy`` ended with, rebuilt from finished data (its
    ``round`` column): the demonstrations' split, then each round's."""
    mask = np.zeros(demos.rows, dtype=bool)
    first = demos.round == 0
    _, held = split_by_episode(demos.episode[first], config.validation_fraction, config.seed)
    mask[first] = held
    for index in np.unique(demos.round[demos.round > 0]):
        rows = demos.round == index
        mask[rows] = _round_held_out(demos.episode[rows])
    return mask


def _round_record(
    index: int,
    beta: float,
    episodes: list[dict[str, Any]],
    successes: list[bool],
    fit_result: FitResult,
) -> dict[str, Any]:
    return {
        "round": index,
        "beta": beta,
        "episodes": len(episodes),
        "rows": int(sum(len(ep["tick"]) for ep in episodes)),
        "successes": int(sum(successes)),
        "policy_validation_loss": fit_result.best_validation_loss,
    }


def round_models(run: PolicyRun) -> dict[str, NormalisedMLP]:
    """The behaviour-cloning policy and the final one, for the card's ablation."""
    return {"bc_only": run.bc_fit.model, "dagger": run.fit.model}
