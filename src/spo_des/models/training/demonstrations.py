"""Expert demonstrations with noise injection (DART), recorded as (s, a, s') transitions.

The expert drives the real PyBullet ``World``, but what is executed is a perturbed
action: the expert's joint velocities plus temporally correlated Gaussian noise (an
AR(1) process, so the arm actually wanders off the nominal path instead of jittering
around it). The row keeps both: ``action`` (what ran, the world model's input) and
``label`` (the expert's clean answer at that state, the policy's target). A policy
trained on the labels has therefore seen how the expert recovers from states its own
small errors lead to (Laskey et al., DART, 2017).

Some ticks are SafeStop holds (``hold_action``): design.md §3.5 starts every chunk that is
requested on a hold with one SafeStop step taken by the cloud's world model, so that
model must have seen an arm braking from motion. Holds start at random ticks and last a
few ticks; their ``label`` is still the expert's action, which is what the policy
should do once the hold ends. The loop that records an episode is DAgger's too
(``recording.py``); only the driver differs.

Every draw comes from generators spawned per episode from one ``SeedSequence``, and
episodes are gathered in id order, so the file's bytes do not depend on ``jobs``.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import asdict, dataclass
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
from numpy.typing import NDArray

from spo_des.core.constants import (
    CONTACT_ERP,
    CONTROL_DT_S,
    N_ARM_JOINTS,
    PHYSICS_SUBSTEPS,
    SOLVER_ITERATIONS,
)
from spo_des.core.storage import atomic_write_table, read_table
from spo_des.models.protocols import BoolArray, FloatArray
from spo_des.models.training.recording import VECTOR_COLUMNS, record
from spo_des.models.training.workers import ordered_map
from spo_des.robot import World, make_task

FILE_NAME = "demonstrations.parquet"
METADATA_KEY = b"spo_des.demonstrations"

IntArray = NDArray[np.int64]


@dataclass(frozen=True)
class CollectConfig:
    """How demonstrations are gathered; every field is recorded in the file's metadata.

    ``noise_rad_s`` is the largest stationary σ of the joint-velocity noise, about a
    tenth of the expert's typical joint speed; each episode draws its own σ uniformly
    in [0, ``noise_rad_s``], so the data holds near-nominal runs (which finish the
    task) as well as strongly perturbed ones (which show the recoveries).
    ``noise_correlation`` 0.5 per 20 ms tick gives the noise a time constant of about
    30 ms. Measured with a fixed σ = 0.05 rad/s at 0.5: the stack_blocks expert finishes
    7 of 8 scenes in 250-390 ticks, the insert_onto_square_peg expert only 2 of 6 (its
    clearance is 4 mm); σ = 0.08 at 0.9 made the stack_blocks expert fail all four
    scenes tried, because it waits to align within 6 mm before it grasps and slow
    noise keeps pushing it out. Failed episodes are kept: their labels are still the
    expert's answers, at exactly the states a learned policy drifts into.
    """

    task: str
    episodes: int
    seed: int = 0
    control_dt_s: float = CONTROL_DT_S
    physics_substeps: int = PHYSICS_SUBSTEPS
    solver_iterations: int = SOLVER_ITERATIONS
    contact_erp: float = CONTACT_ERP
    max_ticks: int = 400
    noise_rad_s: float = 0.05
    noise_correlation: float = 0.5
    hold_probability: float = 0.02  # per tick: a hold starts about once a second
    hold_ticks_max: int = 4


@dataclass(frozen=True)
class Demonstrations:
    """The columns of a demonstrations file as arrays, row ``i`` one transition."""

    task: str
    state_names: tuple[str, ...]
    episode: IntArray
    tick: IntArray
    hold: BoolArray
    round: IntArray  # 0: expert demonstrations; i ≥ 1: DAgger round i (``dagger.py``)
    state: FloatArray
    action: FloatArray
    label: FloatArray
    next_state: FloatArray
    config: dict[str, Any]

    @property
    def rows(self) -> int:
        return int(self.state.shape[0])

    @property
    def episode_count(self) -> int:
        return int(np.unique(self.episode).size)


def _episode_streams(seed: int, episodes: int) -> list[np.random.SeedSequence]:
    return list(np.random.SeedSequence(seed).spawn(episodes))


class NoisyExpert:
    """DART's driver: the expert's action plus AR(1) joint-velocity noise.

    Its σ is drawn once per episode, uniformly in [0, ``noise_rad_s``], then the first
    noise; each tick draws the next noise, ``noise ← ρ·noise + N(0, σ²(1 − ρ²))``.
    """

    def __init__(self, rng: np.random.Generator, config: CollectConfig) -> None:
        self.rng = rng
        self.rho = config.noise_correlation
        sigma = config.noise_rad_s * float(rng.uniform())  # this episode's noise level
        self.innovation = sigma * np.sqrt(1.0 - self.rho**2)
        self.noise = rng.normal(0.0, sigma, N_ARM_JOINTS)

    def draw(self) -> None:
        self.noise = self.rho * self.noise + self.rng.normal(0.0, self.innovation, N_ARM_JOINTS)

    def action(self, state: FloatArray, label: FloatArray) -> FloatArray:
        action = label.copy()
        action[:N_ARM_JOINTS] += self.noise
        return action


def record_episode(
    world: World, child: np.random.SeedSequence, config: CollectConfig
) -> dict[str, Any]:
    """One noisy expert episode until success or ``max_ticks``; columns as lists."""
    return record(world, child, config, lambda rng: NoisyExpert(rng, config))


def _collect_batch(config: CollectConfig, indices: list[int]) -> list[dict[str, Any]]:
    """Episodes ``indices`` in one process, sharing one World (building it costs ~0.3 s)."""
    task = make_task(config.task)
    world = World(
        task,
        control_dt_s=config.control_dt_s,
        physics_substeps=config.physics_substeps,
        solver_iterations=config.solver_iterations,
        contact_erp=config.contact_erp,
    )
    streams = _episode_streams(config.seed, config.episodes)
    try:
        return [record_episode(world, streams[i], config) for i in indices]
    finally:
        world.close()
        task.close()


#: The demonstrations are collected in batches of ``episodes // BATCHES`` (at least one),
#: each batch in a fresh world. The split is part of the data: on groceries an episode
#: depends on the episodes its world ran before (design.md §4.7; measured: 8 episodes
#: collected in batches of 4 and of 1 differ), so it must not follow the worker count.
#: 8 is the split 2 workers always used (``episodes // (4·jobs)``), so the checkpoints
#: built on 2 cores are unchanged.
BATCHES = 8


def _batches(episodes: int) -> list[list[int]]:
    """The episodes' batches, whatever the number of workers that run them."""
    size = max(1, episodes // BATCHES)
    return [list(range(i, min(episodes, i + size))) for i in range(0, episodes, size)]


def collect(
    config: CollectConfig, *, jobs: int = 1, progress: Callable[[int], None] | None = None
) -> pa.Table:
    """All episodes as one table, in episode order; ``progress(n)`` after n more episodes."""
    batches = _batches(config.episodes)
    results: dict[int, list[dict[str, Any]]] = {}
    if jobs <= 1:
        for b, indices in enumerate(batches):
            results[b] = _collect_batch(config, indices)
            if progress:
                progress(len(indices))
    else:
        found = ordered_map(partial(_collect_batch, config), batches, jobs, progress, len)
        results = dict(enumerate(found))
    episodes = [ep for b in range(len(batches)) for ep in results[b]]
    return to_table(config, episodes)


def to_table(
    config: CollectConfig,
    episodes: list[dict[str, Any]],
    rounds: list[int] | None = None,
    extra_meta: dict[str, Any] | None = None,
) -> pa.Table:
    """Fixed-size list columns for the vectors; state names and the config as metadata.

    ``rounds[i]`` is episode ``i``'s DAgger round (all 0, demonstrations, by default).
    """
    rounds = rounds if rounds is not None else [0] * len(episodes)
    task = make_task(config.task)
    names = task.state_names()
    task.close()
    columns: dict[str, pa.Array] = {
        "episode": pa.array([i for i, ep in enumerate(episodes) for _ in ep["tick"]], pa.int32()),
        "tick": pa.array([t for ep in episodes for t in ep["tick"]], pa.int32()),
        "hold": pa.array([h for ep in episodes for h in ep["hold"]], pa.bool_()),
        "round": pa.array(
            [r for r, ep in zip(rounds, episodes, strict=True) for _ in ep["tick"]], pa.int32()
        ),
    }
    for key in VECTOR_COLUMNS:
        rows = [v for ep in episodes for v in ep[key]]
        width = len(names) if key in ("state", "next_state") else task.d_a
        flat = np.asarray(rows, dtype=np.float64).reshape(-1)
        columns[key] = pa.FixedSizeListArray.from_arrays(pa.array(flat), width)
    meta = {"task": config.task, "state_names": list(names), "config": asdict(config)}
    meta.update(extra_meta or {})
    table = pa.table(columns)
    return table.replace_schema_metadata({METADATA_KEY: json.dumps(meta, sort_keys=True)})


def _rounds(table: pa.Table) -> IntArray:
    """The ``round`` column; files written before DAgger existed hold demonstrations only."""
    if "round" not in table.column_names:
        return np.zeros(table.num_rows, dtype=np.int64)
    return table.column("round").to_numpy().astype(np.int64)


def write_demonstrations(folder: Path, table: pa.Table) -> Path:
    """``folder/demonstrations.parquet``, written atomically (temporary name, then rename)."""
    path = folder / FILE_NAME
    atomic_write_table(path, table)
    return path


def demonstrations_path(location: Path) -> Path:
    """A demonstrations file given either itself or the folder that holds it."""
    return location / FILE_NAME if location.is_dir() else location


def read_demonstrations(location: Path) -> Demonstrations:
    """Load a file written by ``write_demonstrations`` (or its folder)."""
    return from_table(read_table(demonstrations_path(location)))


def from_table(table: pa.Table) -> Demonstrations:
    """The arrays of a table built by ``to_table`` (or read from a demonstrations file)."""
    meta = json.loads(table.schema.metadata[METADATA_KEY])

    def matrix(name: str) -> FloatArray:
        column = table.column(name).combine_chunks()
        flat = column.values.to_numpy(zero_copy_only=False)
        return np.asarray(flat, dtype=np.float64).reshape(len(column), column.type.list_size)

    return Demonstrations(
        task=meta["task"],
        state_names=tuple(meta["state_names"]),
        episode=table.column("episode").to_numpy().astype(np.int64),
        tick=table.column("tick").to_numpy().astype(np.int64),
        hold=table.column("hold").to_numpy(zero_copy_only=False).astype(bool),
        round=_rounds(table),
        state=matrix("state"),
        action=matrix("action"),
        label=matrix("label"),
        next_state=matrix("next_state"),
        config=meta["config"],
    )
