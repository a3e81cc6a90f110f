"""The schema's defaults and the typed form of each section."""

from __future__ import annotations

from pathlib import Path

import pytest

from spo_des.scenario import (
    STRATEGY_PARAMS,
    CalibrationConfig,
    CloudConfig,
    CloudSpeedEvent,
    ControlConfig,
    DriftConfig,
    EdgeConfig,
    LinkBandwidthEvent,
    LinkDelayEvent,
    ModelConfig,
    OutageEvent,
    PhysicsConfig,
    PushesConfig,
    PushEvent,
    ScenarioError,
    SensorNoiseConfig,
    parse_scenario,
)


def parse(**document: object) -> object:
    return parse_scenario({"task": "stack_blocks", **document}, source="<t>", base_dir=Path("."))


def test_defaults_of_a_minimal_file(tmp_path: Path) -> None:
    scenario = parse_scenario({"task": "stack_blocks"}, source="x/minimal.yaml", base_dir=tmp_path)
    assert scenario.name == "minimal"
    assert scenario.description == ""
    assert scenario.control == ControlConfig(50.0, 600, 120.0)
    assert scenario.physics == PhysicsConfig(substeps=5, solver_iterations=50, contact_erp=0.08)
    assert scenario.control.tick_us == 20_000
    assert scenario.cloud == CloudConfig(servers=1, base_ms=10.0, per_step_ms=2.0, spread=0.0)
    assert scenario.model == ModelConfig("oracle", None)
    assert scenario.edge == EdgeConfig(
        epsilon_base=None,
        verify_alignment="pre",
        safe_stop="zero_velocity",
        request_timeout_ms=1000.0,
        calibration=CalibrationConfig(episodes=4, seed=1234, variance_floor=None),
    )
    assert scenario.drift == DriftConfig(
        actuation_noise_rad_s=0.0,
        sensor_noise=SensorNoiseConfig(0.0, 0.0, 0.0),
        friction_scale=1.0,
        mass_scale=1.0,
        pushes=PushesConfig(rate_hz=0.0, impulse_ns=0.0, targets=("arm",)),
    )
    assert scenario.network.uplink.delay.mean_ms == 0.0
    assert scenario.network.downlink.delay.mean_ms == 0.0
    assert scenario.outages.sources == ()
    assert scenario.events == ()
    assert (scenario.seed, scenario.replicates, scenario.seeding) == (0, 10, "shared")
    spo = {"k_min": 2, "k_max": 10, "beta": 1, "first_horizon": "k_min_plus_beta"}
    assert [(s.label, s.kind, s.values()) for s in scenario.strategies] == [
        ("blocking", "blocking", {}),
        ("t1sc", "t1sc", {}),
        ("nftc", "nftc", {"k": 10}),
        ("spo", "spo", spo),
        ("open_loop_chunk", "open_loop_chunk", {"k": 10}),
    ]
    assert scenario.report.baselines == ("blocking", "nftc")
    assert [point.index for point in scenario.points()] == [0]


def test_strategy_kinds_are_listed_once() -> None:
    assert list(STRATEGY_PARAMS) == [
        "blocking", "t1sc", "nftc", "spo", "spo_uncertain", "open_loop_chunk",
        "spo_pipelined", "async_threshold", "temporal_ensemble", "frozen_prefix_blend",
    ]  # fmt: skip


def test_labelled_strategies_and_default_baselines() -> None:
    scenario = parse(
        strategies={"spo_k20": {"strategy": "spo", "k_max": 20}, "nftc": {"k": 5}, "t1sc": None}
    )
    assert [(s.label, s.kind, s.values()) for s in scenario.strategies] == [
        (
            "spo_k20",
            "spo",
            {"k_min": 2, "k_max": 20, "beta": 1, "first_horizon": "k_min_plus_beta"},
        ),
        ("nftc", "nftc", {"k": 5}),
        ("t1sc", "t1sc", {}),
    ]
    # `blocking` is not among the strategies, so the default baselines keep only nftc.
    assert scenario.report.baselines == ("nftc",)
    assert scenario.resolved["strategies"]["spo_k20"] == {
        "strategy": "spo",
        "k_min": 2,
        "k_max": 20,
        "beta": 1,
        "first_horizon": "k_min_plus_beta",
    }


def test_events_become_typed_and_keep_their_order() -> None:
    scenario = parse(
        events=[
            {"at_s": 4.0, "kind": "cloud_speed", "factor": 2.0},
            {"at_s": 2.0, "kind": "outage", "duration_ms": 500},
            {"at_s": 3.0, "kind": "link_delay", "link": "both", "delay_ms": 100, "jitter_ms": 10},
            {"at_s": 3.0, "kind": "link_bandwidth", "link": "uplink", "bandwidth_mbps": 5},
            {"at_s": 1.5, "kind": "push", "target": "block", "impulse_ns": [0.5, 0, 0]},
        ]
    )
    assert scenario.events == (
        CloudSpeedEvent(4.0, 2.0),
        OutageEvent(2.0, 500.0),
        LinkDelayEvent(3.0, "both", 100.0, 10.0),
        LinkBandwidthEvent(3.0, "uplink", 5.0),
        PushEvent(1.5, "block", (0.5, 0.0, 0.0)),
    )
    assert [event.at_us for event in scenario.events] == [
        4_000_000,
        2_000_000,
        3_000_000,
        3_000_000,
        1_500_000,
    ]
    assert scenario.resolved["events"][2] == {
        "kind": "link_delay",
        "at_s": 3.0,
        "link": "both",
        "delay_ms": 100.0,
        "jitter_ms": 10.0,
    }


def test_learned_checkpoint_resolves_against_the_scenario_folder(tmp_path: Path) -> None:
    (tmp_path / "mlp.pt").write_bytes(b"")
    scenario = parse_scenario(
        {"task": "stack_blocks", "model": {"kind": "learned", "checkpoint": "mlp.pt"}},
        source="<t>",
        base_dir=tmp_path,
    )
    assert scenario.model == ModelConfig("learned", str(tmp_path / "mlp.pt"))


def test_an_unused_checkpoint_is_not_checked(tmp_path: Path) -> None:
    scenario = parse_scenario(
        {"task": "stack_blocks", "model": {"kind": "oracle", "checkpoint": "later.pt"}},
        source="<t>",
        base_dir=tmp_path,
    )
    assert scenario.model == ModelConfig("oracle", str(tmp_path / "later.pt"))


def test_parse_scenario_leaves_its_input_alone() -> None:
    document = {"task": "stack_blocks", "sweep": {"seed": [1, 2]}}
    scenario = parse_scenario(document, source="<t>", base_dir=Path("."))
    scenario.points()
    assert document == {"task": "stack_blocks", "sweep": {"seed": [1, 2]}}


def test_random_push_targets_are_the_arm_or_movable_objects() -> None:
    scenario = parse(drift={"pushes": {"rate_hz": 0.5, "impulse_ns": 0.2, "targets": ["block"]}})
    assert scenario.drift.pushes == PushesConfig(0.5, 0.2, ("block",))
    with pytest.raises(ScenarioError) as caught:
        parse(drift={"pushes": {"targets": []}})
    assert (caught.value.path, caught.value.message) == (
        "drift.pushes.targets",
        "expected at least one target",
    )


def test_each_strategy_entry_is_resolved_once_and_its_params_kept_as_its_class(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """The kind is resolved when the entry is read, never again: not by the reader's own
    steps, not when an episode builds the strategy (``StrategySpec.make``)."""
    from helpers import run

    import spo_des.scenario.strategies as reader
    import spo_des.strategies.registry as registry

    calls: list[str] = []
    resolve = registry.resolve_strategy

    def counting(name: str) -> type:
        calls.append(name)
        return resolve(name)

    monkeypatch.setattr(registry, "resolve_strategy", counting)
    monkeypatch.setattr(reader, "resolve_strategy", counting)
    scenario = parse(
        strategies={"nftc": {"k": 3}, "spo_k4": {"strategy": "spo", "k_max": 4}},
        control={"max_steps": 5, "time_limit_s": 0.5},
        replicates=1,
    )
    assert calls == ["nftc", "spo"]
    spec = scenario.strategy("spo_k4")
    assert spec.params == registry.STRATEGIES["spo"].Params(k_max=4)
    assert spec.strategy is registry.STRATEGIES["spo"]
    assert spec.values() == {"k_min": 2, "k_max": 4, "beta": 1, "first_horizon": "k_min_plus_beta"}
    assert run(scenario, "spo_k4").row["strategy_kind"] == "spo"
    assert calls == ["nftc", "spo"]
