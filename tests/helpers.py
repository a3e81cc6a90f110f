"""Small scenario builders shared by the episode-level tests (real components, small sizes)."""

from __future__ import annotations

import copy
import math
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa

from spo_des.scenario import Scenario, parse_scenario
from spo_des.sim.verifier import Tube
from spo_des.study.calibrate import settle
from spo_des.study.episode import EpisodeKey, EpisodeResult, run_episode

ROOT = Path(__file__).resolve().parent.parent


def scenario(document: dict[str, Any]) -> Scenario:
    return parse_scenario(copy.deepcopy(document), source="<test>", base_dir=ROOT)


def run(
    scn: Scenario, label: str, *, replicate: int = 0, weights: Any = None, tube: Tube | None = None
) -> EpisodeResult:
    """One episode of strategy ``label`` in ``tube``; without one, in the scenario's ε
    around ``weights`` (unit weights unless given)."""
    spec = scn.strategy(label)
    if tube is None:
        tube = unit_tube(scn) if weights is None else settle(scn, weights)
    return run_episode(scn, EpisodeKey(0, "", label, spec.kind, replicate), tube)


def unit_tube(scn: Scenario) -> Tube:
    """The scenario's ε around unit weights, without calibrating: ``epsilon_base: auto``
    takes the task's default ε (for tests of episodes, not of the tube)."""
    from spo_des.robot import make_task

    task = make_task(scn.task)
    default = (task.epsilon_default, task.epsilon_default)
    return settle(scn, np.ones(task.d_s), default if scn.edge.epsilon_auto else None)


def arrive(env: Any, cloud: Any, arrivals: list[tuple[int, int, int]]) -> None:
    """Put requests into ``cloud`` as ``arrivals`` say (request id, µs after the one
    before, horizon), then run ``env`` to its end."""
    from spo_des.core.messages import Request

    def process() -> Any:
        for request_id, gap_us, horizon in arrivals:
            yield env.timeout(gap_us)
            cloud.put(Request(request_id, int(env.now), np.zeros(1), horizon, False))

    env.process(process())
    env.run()


def table_rows(table: pa.Table) -> list[dict[str, Any]]:
    """``table``'s rows with NaN as ``None``: NaN never equals NaN, so rows that hold the
    same values would otherwise compare unequal (``detect_ticks_mean`` with no push)."""
    return [
        {k: None if isinstance(v, float) and math.isnan(v) else v for k, v in row.items()}
        for row in table.to_pylist()
    ]


#: The paper's spo, as the live tests' scenarios run it unless they say otherwise.
LIVE_SPO = {"spo": {"k_min": 2, "k_max": 10, "beta": 1}}


def live_scenario(
    name: str, *, time_limit_s: float = 2, strategies: dict[str, Any] | None = None
) -> dict[str, Any]:
    """The small stack_blocks scenario the live tests serve and run: 50 Hz, a 20 ms ± 5 ms
    link each way, the oracle, ε 20, seed 0, one replicate."""
    return {
        "name": name,
        "task": "stack_blocks",
        "control": {"rate_hz": 50, "max_steps": 600, "time_limit_s": time_limit_s},
        "network": {"uplink": "delay 20ms 5ms", "downlink": "delay 20ms 5ms"},
        "model": {"kind": "oracle"},
        "edge": {"epsilon_base": 20},
        "strategies": copy.deepcopy(LIVE_SPO if strategies is None else strategies),
        "seed": 0,
        "replicates": 1,
    }
