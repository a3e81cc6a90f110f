"""Sweeps: grid products in the order written, zip groups, labels, bad values."""

from __future__ import annotations

from pathlib import Path

import pytest

from spo_des.scenario import ScenarioError, load_scenario, parse_scenario


def write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "sweep.yaml"
    path.write_text(text)
    return path


def test_no_sweep_is_one_point() -> None:
    scenario = parse_scenario({"task": "stack_blocks"}, source="<t>", base_dir=Path("."))
    [point] = scenario.points()
    assert (point.index, point.label, point.values) == (0, "", {})
    assert point.scenario is scenario


def test_grid_is_the_product_in_written_order(tmp_path: Path) -> None:
    path = write(
        tmp_path,
        "task: stack_blocks\n"
        "sweep:\n"
        "  network.rtt_ms: [50, 150]\n"
        "  strategies.spo.k_max: [5, 10, 20]\n",
    )
    points = load_scenario(path, ["strategies={spo: {}}"]).points()
    assert [(p.index, p.values) for p in points] == [
        (0, {"network.rtt_ms": 50, "strategies.spo.k_max": 5}),
        (1, {"network.rtt_ms": 50, "strategies.spo.k_max": 10}),
        (2, {"network.rtt_ms": 50, "strategies.spo.k_max": 20}),
        (3, {"network.rtt_ms": 150, "strategies.spo.k_max": 5}),
        (4, {"network.rtt_ms": 150, "strategies.spo.k_max": 10}),
        (5, {"network.rtt_ms": 150, "strategies.spo.k_max": 20}),
    ]
    assert points[4].label == "network.rtt_ms=150, strategies.spo.k_max=10"
    assert [
        (p.scenario.network.uplink.delay.mean_ms, p.scenario.strategy("spo").params.k_max)
        for p in points
    ] == [(25.0, 5), (25.0, 10), (25.0, 20), (75.0, 5), (75.0, 10), (75.0, 20)]
    assert all(p.scenario.sweep.axes == () for p in points)


def test_zip_groups_vary_together_at_their_place(tmp_path: Path) -> None:
    path = write(
        tmp_path,
        "task: stack_blocks\n"
        "sweep:\n"
        "  zip:\n"
        "    - {network.uplink: ['delay 10ms', 'delay 40ms'], cloud.base_ms: [1, 4]}\n"
        "  seed: [7, 8]\n",
    )
    points = load_scenario(path).points()
    assert [p.label for p in points] == [
        "network.uplink=delay 10ms, cloud.base_ms=1, seed=7",
        "network.uplink=delay 10ms, cloud.base_ms=1, seed=8",
        "network.uplink=delay 40ms, cloud.base_ms=4, seed=7",
        "network.uplink=delay 40ms, cloud.base_ms=4, seed=8",
    ]
    assert [
        (p.scenario.network.uplink.delay.mean_ms, p.scenario.cloud.base_ms, p.scenario.seed)
        for p in points
    ] == [(10.0, 1.0, 7), (10.0, 1.0, 8), (40.0, 4.0, 7), (40.0, 4.0, 8)]


def test_labels_write_structured_values_in_flow_style() -> None:
    document = {
        "task": "stack_blocks",
        "sweep": {
            "strategies": [{"spo": {"k_max": 4}}, {"nftc": None}],
            "edge.epsilon_base": [0.5],
        },
    }
    points = parse_scenario(document, source="<t>", base_dir=Path(".")).points()
    assert [p.label for p in points] == [
        "strategies={spo: {k_max: 4}}, edge.epsilon_base=0.5",
        "strategies={nftc: null}, edge.epsilon_base=0.5",
    ]
    assert [[s.label for s in p.scenario.strategies] for p in points] == [["spo"], ["nftc"]]


def test_a_bad_sweep_value_names_the_sweep_entry(tmp_path: Path) -> None:
    path = write(
        tmp_path,
        "task: stack_blocks\n"
        "sweep:\n"
        "  seed: [1]\n"
        "  zip:\n"
        "    - network.rtt_ms: [10, 20]\n"
        "      control.rate_hz: [50, -1]\n",
    )
    with pytest.raises(ScenarioError) as caught:
        load_scenario(path)
    error = caught.value
    assert (error.file, error.path, error.line, error.message) == (
        str(path),
        "sweep.zip[0].control.rate_hz",
        6,
        "expected a number > 0, got -1 (sweep point 1: seed=1, network.rtt_ms=20,"
        " control.rate_hz=-1)",
    )


def test_a_sweep_error_deeper_than_the_entry_names_the_inner_field(tmp_path: Path) -> None:
    path = write(tmp_path, "task: stack_blocks\nsweep:\n  strategies.spo: [{k: 3}]\n")
    with pytest.raises(ScenarioError) as caught:
        load_scenario(path)
    assert str(caught.value) == (
        f"{path}:3: sweep.strategies.spo: strategies.spo.k: unknown field (known fields:"
        " beta, first_horizon, k_max, k_min, strategy) (sweep point 0: strategies.spo={k: 3})"
    )


@pytest.mark.parametrize(
    ("sweep", "path", "message"),
    [
        ({"seed": []}, "sweep.seed", "expected a non-empty list of values"),
        ({"seed": 3}, "sweep.seed", "expected a list, got the number 3"),
        (
            {"zip": [{"seed": [1, 2], "replicates": [1]}]},
            "sweep.zip[0].replicates",
            "has 1 values but seed has 2; the lists of a zip group go together,"
            " so they must be equally long",
        ),
        (
            {"network": [{}], "network.rtt_ms": [1]},
            "sweep.network.rtt_ms",
            "overlaps the sweep entry network",
        ),
        ({"sweep.seed": [1]}, "sweep.sweep.seed", "a sweep cannot vary the sweep itself"),
        ({"seed.x": [1]}, "sweep.seed.x", "is the number 0, not a mapping; cannot set seed.x"),
    ],
)
def test_malformed_sweeps(sweep: dict[str, object], path: str, message: str) -> None:
    with pytest.raises(ScenarioError) as caught:
        parse_scenario(
            {"task": "stack_blocks", "seed": 0, "sweep": sweep}, source="<t>", base_dir=Path(".")
        )
    assert (caught.value.path, caught.value.message) == (path, message)


def test_a_sweep_whose_values_change_nothing_is_an_error():
    # Both links set their own delay, so the rtt_ms shorthand is overridden everywhere.
    from pathlib import Path

    from spo_des.scenario import ScenarioError, parse_scenario

    document = {
        "task": "stack_blocks",
        "network": {"uplink": "delay 10ms", "downlink": "delay 10ms"},
        "sweep": {"network.rtt_ms": [40, 120]},
    }
    with pytest.raises(ScenarioError) as caught:
        parse_scenario(document, source="x.yaml", base_dir=Path("."))
    assert caught.value.path == "sweep"
    assert "network.rtt_ms=40" in caught.value.message
