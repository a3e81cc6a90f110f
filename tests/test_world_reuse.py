"""A reused world and replica give the same episode as fresh ones, on a contact-rich task."""

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
from helpers import scenario

from spo_des.episode import EpisodeKey, run_episode
from spo_des.resources import EpisodeResources
from spo_des.results import EPISODE_SCHEMA
from spo_des.robot import make_task

DOCUMENT = {
    "task": "insert_onto_square_peg",
    "control": {"max_steps": 120},
    "network": {"rtt_ms": 60, "jitter_ms": 5},
    "strategies": {"nftc": {"k": 10}},
    "replicates": 2,
}


def test_an_episode_after_another_equals_the_same_episode_alone():
    scn = scenario(DOCUMENT)
    weights = np.ones(make_task(scn.task).d_s)
    keys = [EpisodeKey(0, "", "nftc", "nftc", r) for r in (0, 1)]
    with EpisodeResources() as shared:
        after = [run_episode(scn, key, weights, shared) for key in keys][1]
    alone = run_episode(scn, keys[1], weights)
    assert _bytes(after.ticks) == _bytes(alone.ticks)
    assert _bytes(_row(after)) == _bytes(_row(alone))


def _row(result):
    return pa.Table.from_pylist([result.row], schema=EPISODE_SCHEMA)


def _bytes(table):  # NaN-safe exact comparison: the bytes the run folder would hold
    sink = pa.BufferOutputStream()
    pq.write_table(table, sink)
    return sink.getvalue().to_pybytes()
