"""Each broken scenario names the exact field and line at fault (tests/data/bad_scenarios)."""

from __future__ import annotations

from pathlib import Path

import pytest

from spo_des.robot import TASKS
from spo_des.scenario import STRATEGY_PARAMS, ScenarioError, load_scenario, parse_scenario

BAD = Path(__file__).parent / "data" / "bad_scenarios"
TASK_NAMES = ", ".join(TASKS)
KINDS = ", ".join(STRATEGY_PARAMS)

# file → (path, line, message)
EXPECTED: dict[str, tuple[str, int | None, str]] = {
    "wrong_type.yaml": ("control.rate_hz", 4, "expected a number, got the string 'fast'"),
    "unknown_key_top.yaml": (
        "stratgies",
        3,
        "unknown field (known fields: name, description, task, control, physics, network,"
        " outages, events, cloud, model, edge, drift, strategies, seed, seeding, replicates,"
        " report, sweep)",
    ),
    "unknown_key_nested.yaml": (
        "edge.calibration.sede",
        6,
        "unknown field (known fields: alpha, episodes, epsilon_rule, hold_share, "
        "hold_ticks_max, hold_ticks_min, horizon, kind, seed, variance_floor)",
    ),
    "negative_delay.yaml": ("events[1].delay_ms", 8, "expected a number ≥ 0, got -5"),
    "negative_network_delay.yaml": (
        "network.uplink.delay.mean_ms",
        6,
        "expected a number ≥ 0, got -30",
    ),
    "kmin_above_kmax.yaml": ("strategies.spo.k_max", 6, "k_min (12) must not exceed k_max (8)"),
    "missing_task.yaml": ("task", None, "is required but missing"),
    "unknown_task.yaml": ("task", 2, f"expected one of {TASK_NAMES}; got 'pick_cherries'"),
    "unknown_strategy_kind.yaml": (
        "strategies.fast.strategy",
        6,
        f"expected one of {KINDS}, a name registered under the 'spo_des.strategies' entry "
        "points, or 'package.module:StrategyClass'; got 'warp_drive'",
    ),
    "bad_netem.yaml": (
        "network.downlink",
        5,
        "bad token 'sometimes': not a supported netem option",
    ),
    "yaml_syntax.yaml": ("", 4, "YAML syntax error: expected ',' or ']', but got '}'"),
    "missing_file.yaml": (
        "model.checkpoint",
        5,
        f"no such file: {BAD.resolve() / 'checkpoints' / 'no_such_model.pt'}",
    ),
    "empty_strategies.yaml": ("strategies", 3, "expected at least one strategy"),
    "bad_sweep_value.yaml": (
        "sweep.strategies.spo.k_min",
        6,
        "expected an integer ≥ 1, got 0 (sweep point 1: strategies.spo.k_min=0)",
    ),
    "duplicate_key.yaml": ("replicates", 5, "duplicate key (first written on line 3)"),
    "missing_profile.yaml": (
        "cloud.service.samples_file",
        5,
        f"no such file: {BAD.resolve() / 'profiles' / 'no_such_profile.parquet'}",
    ),
    "broken_profile.yaml": (
        "cloud.service.samples_file",
        5,
        f"{BAD.resolve() / 'profiles' / 'not_parquet.parquet'}: "
        "not a Parquet file, or a damaged one",
    ),
    "unknown_key_cloud.yaml": (
        "cloud.base_msec",
        4,
        "unknown field (known fields: base_ms, batch_cost, batch_window_ms, per_step_ms, robots, "
        "servers, service, shared_outages, spread)",
    ),
}


def test_every_bad_file_has_an_expectation() -> None:
    assert sorted(p.name for p in BAD.glob("*.yaml")) == sorted(EXPECTED)


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_bad_scenario_names_field_and_line(name: str) -> None:
    path, line, message = EXPECTED[name]
    with pytest.raises(ScenarioError) as caught:
        load_scenario(BAD / name)
    error = caught.value
    assert (error.file, error.path, error.line, error.message) == (
        str(BAD / name),
        path,
        line,
        message,
    )


def test_error_text_reads_file_line_path_message() -> None:
    with pytest.raises(ScenarioError) as caught:
        load_scenario(BAD / "kmin_above_kmax.yaml")
    assert str(caught.value) == (
        f"{BAD / 'kmin_above_kmax.yaml'}:6: strategies.spo.k_max: k_min (12) must not exceed"
        " k_max (8)"
    )


def test_error_text_without_line_or_path() -> None:
    assert str(ScenarioError("a.yaml", "task", None, "is required")) == "a.yaml: task: is required"
    assert str(ScenarioError("a.yaml", "", 3, "YAML syntax error: x")) == (
        "a.yaml:3: YAML syntax error: x"
    )


def test_missing_scenario_file(tmp_path: Path) -> None:
    path = tmp_path / "absent.yaml"
    with pytest.raises(ScenarioError) as caught:
        load_scenario(path)
    assert (caught.value.file, caught.value.path, caught.value.line) == (str(path), "", None)
    assert caught.value.message == "no such scenario file"


def test_top_level_must_be_a_mapping(tmp_path: Path) -> None:
    path = tmp_path / "list.yaml"
    path.write_text("# a list\n- task: stack_blocks\n")
    with pytest.raises(ScenarioError) as caught:
        load_scenario(path)
    assert (caught.value.path, caught.value.line, caught.value.message) == (
        "<top>",
        2,
        "expected a mapping, got a list",
    )


def test_unsafe_yaml_tag_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "tag.yaml"
    path.write_text("task: stack_blocks\nseed: !!python/object/apply:os.getpid []\n")
    with pytest.raises(ScenarioError) as caught:
        load_scenario(path)
    assert (caught.value.path, caught.value.line, caught.value.message) == (
        "seed",
        2,
        "YAML tag 'tag:yaml.org,2002:python/object/apply:os.getpid' is not allowed here",
    )


@pytest.mark.parametrize(
    ("document", "path", "message"),
    [
        ({"task": "stack_blocks", "seed": -1}, "seed", "expected an integer ≥ 0, got -1"),
        ({"task": "stack_blocks", "replicates": 0}, "replicates", "expected an integer ≥ 1, got 0"),
        (
            {"task": "stack_blocks", "events": [{"at_s": -1, "kind": "outage"}]},
            "events[0].at_s",
            "expected a number ≥ 0, got -1",
        ),
        (
            {"task": "stack_blocks", "events": [{"at_s": 1, "kind": "quake"}]},
            "events[0].kind",
            "expected one of outage, link_delay, link_bandwidth, cloud_speed, push; got 'quake'",
        ),
        (
            {"task": "stack_blocks", "events": [{"at_s": 1, "kind": "push", "target": "base"}]},
            "events[0].target",
            "expected one of arm, block; got 'base'",
        ),
        (
            {
                "task": "stack_blocks",
                "events": [{"at_s": 1, "kind": "push", "target": "arm", "impulse_ns": [1, 2]}],
            },
            "events[0].impulse_ns",
            "expected a list [x, y, z] of 3 numbers, got 2 items",
        ),
        (
            {"task": "stack_blocks", "strategies": {"k20": {"k": 20}}},
            "strategies.k20",
            f"'k20' is not a strategy kind ({KINDS}); name the kind with `strategy:`",
        ),
        (
            {"task": "stack_blocks", "strategies": {"nftc": {"k_max": 3}}},
            "strategies.nftc.k_max",
            "unknown field (known fields: k, strategy)",
        ),
        (
            {"task": "stack_blocks", "strategies": {"spo": {"k_min": 20}}},
            "strategies.spo.k_min",
            "k_min (20) must not exceed k_max (10)",
        ),
        (
            {"task": "stack_blocks", "strategies": {"spo": {}}, "report": {"baselines": ["nftc"]}},
            "report.baselines[0]",
            "expected one of spo; got 'nftc'",
        ),
        (
            {"task": "stack_blocks", "edge": {"safe_stop": "emergency_brake"}},
            "edge.safe_stop",
            "expected one of zero_velocity, jerk_limited; got 'emergency_brake'",
        ),
        (
            {
                "task": "stack_blocks",
                "control": {"physics_substeps": 5},
                "physics": {"substeps": 4},
            },
            "control.physics_substeps",
            "moved to `physics.substeps`, which this file also gives: keep only that one",
        ),
        (
            {"task": "stack_blocks", "physics": {"contact_erp": 0}},
            "physics.contact_erp",
            "expected a number > 0, got 0",
        ),
        (
            {"task": "stack_blocks", "name": "a/b"},
            "name",
            "expected letters, digits, '_', '-' or '.' (it names a folder)",
        ),
    ],
)
def test_in_memory_document_errors(document: dict[str, object], path: str, message: str) -> None:
    with pytest.raises(ScenarioError) as caught:
        parse_scenario(document, source="<test>", base_dir=Path("."))
    error = caught.value
    assert (error.file, error.path, error.line, error.message) == ("<test>", path, None, message)
