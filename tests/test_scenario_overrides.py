"""`--set path=value` overrides: applied to the raw document, validated like the file."""

from __future__ import annotations

from pathlib import Path

import pytest

from spo_des.scenario import ScenarioError, load_scenario

FIRST = "k_min_plus_beta"  # spo's default first_horizon

BASE = """\
task: stack_blocks
replicates: 10
network: {rtt_ms: 150}
strategies:
  blocking: {}
  spo: {k_min: 2, k_max: 10}
events:
  - {kind: outage, at_s: 1.0, duration_ms: 100}
"""


@pytest.fixture
def scenario_file(tmp_path: Path) -> Path:
    path = tmp_path / "base.yaml"
    path.write_text(BASE)
    return path


def test_overrides_change_the_fields(scenario_file: Path) -> None:
    scenario = load_scenario(
        scenario_file,
        [
            "network.rtt_ms=100",
            "strategies.spo.k_max=20",
            "replicates=3",
            "events[0].duration_ms=250",
            "control.rate_hz=100",  # a section the file does not write
        ],
    )
    assert scenario.network.uplink.delay.mean_ms == 50.0
    assert scenario.network.downlink.delay.mean_ms == 50.0
    assert scenario.strategy("spo").values() == {
        "k_min": 2,
        "k_max": 20,
        "beta": 1,
        "first_horizon": FIRST,
    }
    assert scenario.replicates == 3
    assert scenario.events[0].duration_ms == 250.0
    assert scenario.control.rate_hz == 100.0
    assert scenario.resolved["replicates"] == 3


def test_override_values_are_yaml(scenario_file: Path) -> None:
    scenario = load_scenario(
        scenario_file,
        ["strategies={nftc: {k: 4}, spo_k5: {strategy: spo, k_max: 5}}", "name=renamed"],
    )
    assert [(s.label, s.kind, s.values()) for s in scenario.strategies] == [
        ("nftc", "nftc", {"k": 4}),
        ("spo_k5", "spo", {"k_min": 2, "k_max": 5, "beta": 1, "first_horizon": FIRST}),
    ]
    assert scenario.name == "renamed"


def test_later_override_wins_and_null_restores_default(scenario_file: Path) -> None:
    scenario = load_scenario(scenario_file, ["seed=4", "seed=9", "strategies.spo.k_max=null"])
    assert scenario.seed == 9
    assert scenario.strategy("spo").params.k_max == 10


def test_appending_an_event(scenario_file: Path) -> None:
    scenario = load_scenario(scenario_file, ["events[1]={kind: cloud_speed, at_s: 2, factor: 3}"])
    assert [event.kind for event in scenario.events] == ["outage", "cloud_speed"]


@pytest.mark.parametrize(
    ("override", "path", "message"),
    [
        ("replicates.count=3", "replicates",
         "is the number 10, not a mapping; cannot set replicates.count"),
        ("strategies.spo.k_min.x=1", "strategies.spo.k_min",
         "is the number 2, not a mapping; cannot set strategies.spo.k_min.x"),
        ("events[5].at_s=1", "events", "has 1 items; cannot set events[5].at_s"),
        ("events.at_s=1", "events", "is a list, not a mapping; cannot set events.at_s"),
        ("network..rtt_ms=1", "network..rtt_ms",
         "is not a field path (names joined by '.', list items as [i])"),
        ("replicates", "replicates", "expected path=value"),
        ("seed=[1", "seed", "value is not YAML: expected ',' or ']', but got '<stream end>'"),
    ],
)  # fmt: skip
def test_bad_override_path_errors_with_file_set(
    scenario_file: Path, override: str, path: str, message: str
) -> None:
    with pytest.raises(ScenarioError) as caught:
        load_scenario(scenario_file, [override])
    error = caught.value
    assert (error.file, error.path, error.line, error.message) == ("--set", path, None, message)


def test_bad_override_value_is_blamed_on_set(scenario_file: Path) -> None:
    with pytest.raises(ScenarioError) as caught:
        load_scenario(scenario_file, ["strategies.spo.k_min=-2"])
    assert str(caught.value) == "--set: strategies.spo.k_min: expected an integer ≥ 1, got -2"


def test_bad_value_under_an_overridden_mapping_is_blamed_on_set(scenario_file: Path) -> None:
    with pytest.raises(ScenarioError) as caught:
        load_scenario(scenario_file, ["network={rtt_ms: -1}"])
    assert (caught.value.file, caught.value.path, caught.value.line) == (
        "--set",
        "network.rtt_ms",
        None,
    )


def test_untouched_fields_keep_their_lines(scenario_file: Path) -> None:
    with pytest.raises(ScenarioError) as caught:
        load_scenario(scenario_file, ["network.rtt_ms=100", "strategies.spo.k_min=12"])
    # k_min came from --set, k_max from line 6 of the file: the written bound is blamed.
    assert (caught.value.file, caught.value.path, caught.value.line) == (
        str(scenario_file),
        "strategies.spo.k_max",
        6,
    )


def test_a_field_created_by_an_override_is_blamed_on_set(scenario_file: Path) -> None:
    with pytest.raises(ScenarioError) as caught:
        load_scenario(scenario_file, ["strategies.blocking.k.x=1"])
    error = caught.value
    assert (error.file, error.path, error.line, error.message) == (
        "--set",
        "strategies.blocking.k",
        None,
        "unknown field (known fields: strategy)",
    )
