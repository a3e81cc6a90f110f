"""An episode gives the same bytes whatever ran before it in the same worker, on every task.

The worker's worlds and models are kept across episodes (``EpisodeResources``); what
an earlier episode leaves in Bullet must not reach a later one. Groceries is the
sensitive case: its resting compound shapes keep contact history that the clean
snapshot alone did not remove (docs/design.md §4.7).
"""

import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from helpers import scenario, unit_tube

from spo_des.core.results import EPISODE_SCHEMA
from spo_des.study.episode import EpisodeKey, run_episode
from spo_des.study.resources import EpisodeResources

#: Long enough for each task's first grasp, so contacts are made and broken.
STEPS = {"stack_blocks": 120, "insert_onto_square_peg": 120, "put_groceries_in_cupboard": 250}
OTHER_TASK = {
    "stack_blocks": "insert_onto_square_peg",
    "insert_onto_square_peg": "put_groceries_in_cupboard",
    "put_groceries_in_cupboard": "stack_blocks",
}


def _scenario(task):
    return scenario(
        {
            "task": task,
            "control": {"max_steps": STEPS[task]},
            "network": {"rtt_ms": 60, "jitter_ms": 5},
            "strategies": {"nftc": {"k": 10}, "spo": {}},
            "replicates": 2,
        }
    )


def _episode(task, label, replicate, resources=None):
    scn = _scenario(task)
    return run_episode(scn, EpisodeKey(0, "", label, label, replicate), unit_tube(scn), resources)


@pytest.mark.parametrize("task", sorted(STEPS))
def test_an_episode_gives_the_same_bytes_fresh_and_after_other_episodes(task):
    alone = _episode(task, "spo", 0)
    with EpisodeResources() as shared:
        _episode(OTHER_TASK[task], "nftc", 0, shared)
        _episode(task, "nftc", 1, shared)  # the same worlds, another strategy and scene
        after = _episode(task, "spo", 0, shared)
    assert _bytes(after.ticks) == _bytes(alone.ticks)
    assert _bytes(_row(after)) == _bytes(_row(alone))


def test_a_world_untouched_since_it_was_built_is_not_rebuilt():
    with EpisodeResources() as shared:
        world = shared.edge_world(_scenario("stack_blocks"))
        world.make_fresh()
        assert world.rebuilds == 0
        _episode("stack_blocks", "nftc", 0, shared)
        _episode("stack_blocks", "nftc", 1, shared)
        assert world.rebuilds == 1  # the second episode's start


def _row(result):
    return pa.Table.from_pylist([result.row], schema=EPISODE_SCHEMA)


def _bytes(table):  # NaN-safe exact comparison: the bytes the run folder would hold
    sink = pa.BufferOutputStream()
    pq.write_table(table, sink)
    return sink.getvalue().to_pybytes()
