"""Every file in scenarios/ validates, and its resolved document reads back as the same scenario."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from spo_des.scenario import Scenario, dump_scenario, load_scenario

SCENARIOS = Path(__file__).parent.parent / "scenarios"
FILES = sorted(SCENARIOS.glob("*.yaml"))


def reload(scenario: Scenario, folder: Path) -> Scenario:
    """Write the resolved document where a run would, and load it from there."""
    path = folder / "scenario.yaml"
    path.write_text(dump_scenario(scenario))
    return load_scenario(path)


def test_the_shipped_scenarios_are_found() -> None:
    assert {"handover.yaml", "paper_oracle.yaml"} <= {path.name for path in FILES}


@pytest.mark.parametrize("path", FILES, ids=[path.stem for path in FILES])
def test_scenario_file_validates_and_round_trips(path: Path, tmp_path: Path) -> None:
    scenario = load_scenario(path)
    assert scenario.name == path.stem
    again = reload(scenario, tmp_path)
    assert again == scenario
    assert again.resolved == scenario.resolved
    assert [(p.label, p.scenario) for p in again.points()] == [
        (p.label, p.scenario) for p in scenario.points()
    ]


def test_resolved_is_plain_yaml(tmp_path: Path) -> None:
    scenario = load_scenario(SCENARIOS / "handover.yaml")
    assert yaml.safe_load(yaml.safe_dump(scenario.resolved)) == scenario.resolved
    assert list(scenario.resolved) == [
        "name", "description", "task", "control", "physics", "network", "outages", "events",
        "cloud", "model", "edge", "drift", "strategies", "seed", "seeding", "replicates",
        "report", "sweep",
    ]  # fmt: skip
    assert scenario.resolved["seeding"] == "shared"  # the default (design.md §6.3)
    assert scenario.resolved["control"] == {
        "rate_hz": 50.0,
        "max_steps": 600,
        "time_limit_s": 120.0,
        "quiescence": {
            "skip_holds": True,
            "joint_vel_rad_s": 0.005,
            "finger_vel_m_s": 0.001,
            "linear_m_s": 0.002,
            "angular_rad_s": 0.02,
        },
    }


def test_round_trip_of_a_sweep_over_the_network_shorthand(tmp_path: Path) -> None:
    """The full link form outranks `network.rtt_ms`, so a swept network is kept as written."""
    source = tmp_path / "src"
    source.mkdir()
    (source / "delays.txt").write_text("10\n20\n")
    path = source / "swept.yaml"
    path.write_text(
        "task: stack_blocks\n"
        "network: {rtt_ms: 100, downlink: {delay: {samples_file: delays.txt}}}\n"
        "events:\n"
        "  - {kind: push, at_s: 3, target: block, impulse_ns: [0, 1, 0]}\n"
        "  - {kind: link_delay, at_s: 1, link: both, delay_ms: 80}\n"
        "strategies: {blocking: {}, spo: {}}\n"
        "sweep:\n"
        "  network.rtt_ms: [20, 60]\n"
        "  zip: [{'events[0].at_s': [1, 2], strategies: [{spo: {}}, {nftc: {}}]}]\n"
    )
    scenario = load_scenario(path)
    run_folder = tmp_path / "results"
    run_folder.mkdir()
    again = reload(scenario, run_folder)
    assert again == scenario
    assert again.resolved["network"]["downlink"]["delay"]["samples_file"] == str(
        source / "delays.txt"
    )
    assert [p.scenario for p in again.points()] == [p.scenario for p in scenario.points()]
    assert [
        (p.scenario.network.uplink.delay.mean_ms, p.scenario.report.baselines)
        for p in scenario.points()
    ] == [(10.0, ()), (10.0, ("nftc",)), (30.0, ()), (30.0, ("nftc",))]


def test_paper_oracle_holds_the_papers_numbers() -> None:
    scenario = load_scenario(SCENARIOS / "paper_oracle.yaml")
    assert scenario.task == "stack_blocks"
    assert (scenario.control.rate_hz, scenario.control.max_steps) == (50.0, 600)
    for link in (scenario.network.uplink, scenario.network.downlink):
        assert (link.delay.distribution, link.delay.mean_ms, link.delay.jitter_ms) == (
            "uniform",
            75.0,
            15.0,
        )
    assert scenario.edge.epsilon_base == 20.0
    assert [(s.label, s.values()) for s in scenario.strategies] == [
        ("blocking", {}),
        ("t1sc", {}),
        ("nftc", {"k": 10}),
        ("spo", {"k_min": 2, "k_max": 10, "beta": 1, "first_horizon": "k_min_plus_beta"}),
        ("spo_pipelined", {**scenario.strategy("spo_pipelined").values(), "k_max": 10}),
    ]
    assert scenario.outages.sources == ()
    assert scenario.replicates == 10


def test_handover_outages() -> None:
    scenario = load_scenario(SCENARIOS / "handover.yaml")
    assert scenario.outages.mode == "buffer"
    assert [
        (s.kind, s.rate_hz, s.duration.low_ms, s.duration.high_ms) for s in scenario.outages.sources
    ] == [("poisson", 0.25, 30.0, 150.0), ("poisson", 0.016667, 1000.0, 3000.0)]
    assert scenario.network.uplink.delay.mean_ms * 2 == 60.0
    assert [s.label for s in scenario.strategies] == [
        "blocking", "t1sc", "nftc", "spo", "spo_pipelined",
    ]  # fmt: skip


def test_round_trip_of_every_outage_kind_and_link_field(tmp_path: Path) -> None:
    data = Path(__file__).parent / "data"
    scenario = load_scenario(SCENARIOS / "paper_oracle.yaml", [
        "outages={mode: drop, sources: ["
        " {kind: list, intervals: [{start_s: 2.0, duration_ms: 500}, [5.0, 100]]},"
        " {kind: periodic, period_s: 4, duration_ms: 80, offset_s: 1},"
        " {kind: poisson, rate_hz: 0.25, duration: {distribution: lognormal, median_ms: 60,"
        " sigma: 0.5}},"
        " {kind: poisson, rate_hz: 0.1, duration_ms: 50},"
        " {kind: markov, mean_good_s: 4, mean_bad_ms: 80},"
        f" {{kind: trace, file: {data / 'network_outages.txt'}}}]}}",
        "network.uplink={netem: 'delay 30ms 3ms loss gemodel 1% 10%', ordering: none,"
        f" bandwidth_mbps: 20, transport: unreliable, delay: {{samples_file: "
        f"{data / 'network_delay_samples_ms.txt'}}}}}",
    ])  # fmt: skip
    assert [source.kind for source in scenario.outages.sources] == [
        "list", "periodic", "poisson", "poisson", "markov", "trace",
    ]  # fmt: skip
    again = reload(scenario, tmp_path)
    assert again == scenario
    assert again.resolved == scenario.resolved


def test_round_trip_of_the_residual_tube_with_an_automatic_epsilon(tmp_path: Path) -> None:
    scenario = load_scenario(SCENARIOS / "handover.yaml", [
        "edge.calibration={kind: residual, alpha: 0.05, horizon: 5}",
        "edge.epsilon_base=auto",
    ])  # fmt: skip
    assert scenario.resolved["edge"]["epsilon_base"] == "auto"
    assert "epsilon_auto" not in scenario.resolved["edge"]
    again = reload(scenario, tmp_path)
    assert again == scenario
    assert again.resolved == scenario.resolved
