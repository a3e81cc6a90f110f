"""netem strings and the network/outages sections of a scenario."""

from __future__ import annotations

from pathlib import Path

import pytest

from spo_des.network import (
    DelayConfig,
    DurationConfig,
    LinkConfig,
    LossConfig,
    OutagesConfig,
    OutageSourceConfig,
    parse_netem,
    parse_network,
    parse_outages,
)
from spo_des.schema.fields import FieldError, Fields

DATA = Path(__file__).parent / "data"


def network(raw: object) -> tuple[LinkConfig, LinkConfig]:
    config = parse_network(Fields(raw, "network"), base_dir=DATA)
    return config.uplink, config.downlink


def test_full_netem_string() -> None:
    text = "delay 75ms 15ms 25% distribution normal loss random 0.5% rate 20mbit"
    assert parse_netem(text, "x") == {
        "mean_ms": 75.0,
        "jitter_ms": 15.0,
        "correlation": 0.25,
        "distribution": "normal",
        "loss_model": "random",
        "p": 0.005,
        "r": 0.0,
        "one_minus_h": 0.0,
        "one_minus_k": 0.0,
        "bandwidth_mbps": 20.0,
    }


def test_jitter_without_distribution_is_uniform_and_no_jitter_is_constant() -> None:
    up, down = network({"uplink": "delay 30ms 5ms", "downlink": "delay 30ms"})
    assert up.delay == DelayConfig("uniform", 30.0, 5.0, 0.0, None)
    assert down.delay == DelayConfig("constant", 30.0, 0.0, 0.0, None)


def test_gemodel_takes_p_r_one_minus_h_one_minus_k() -> None:
    up, _ = network({"uplink": "loss gemodel 1% 10% 70% 0.1%"})
    assert up.loss == LossConfig("gemodel", 0.01, 0.1, 0.7, 0.001)


def test_gemodel_defaults_are_iproute2s() -> None:
    up, _ = network({"uplink": "loss gemodel 2%"})
    assert up.loss == LossConfig("gemodel", 0.02, 0.98, 1.0, 0.0)


def test_bare_loss_is_random_and_bare_percent_reads_as_percent() -> None:
    assert network({"uplink": "loss 1%"})[0].loss == LossConfig("random", 0.01)
    assert network({"uplink": "loss random 2"})[0].loss == LossConfig("random", 0.02)


@pytest.mark.parametrize(
    ("token", "ms"),
    [("1.5s", 1500.0), ("300us", 0.3), ("300", 0.3), ("20msec", 20.0), ("2secs", 2000.0)],
)
def test_time_units(token: str, ms: float) -> None:
    assert parse_netem(f"delay {token}", "x")["mean_ms"] == pytest.approx(ms)


@pytest.mark.parametrize(
    ("token", "mbps"),
    [
        ("500kbit", 0.5),
        ("1gbit", 1000.0),
        ("20Mbit", 20.0),
        ("1000bps", 0.008),  # tc: bps is bytes per second
        ("2mbps", 16.0),
        ("1000", 0.008),  # tc: a bare rate is bytes per second
        ("1mibit", 1.048576),
    ],
)
def test_rate_units(token: str, mbps: float) -> None:
    assert parse_netem(f"rate {token}", "x")["bandwidth_mbps"] == pytest.approx(mbps)


@pytest.mark.parametrize(
    ("text", "token"),
    [
        ("delay 75xs", "75xs"),
        ("delay 75ms reorder 25%", "reorder"),
        ("delay 10ms 2ms distribution weibull", "weibull"),
        ("loss random 1% 25%", "25%"),
        ("rate 20mbit 10", "10"),
        ("loss state 1% 2%", "state"),
        ("delay", "delay"),
        ("loss 120%", "120%"),
        ("rate fast", "fast"),
    ],
)
def test_bad_netem_strings_name_the_token(text: str, token: str) -> None:
    with pytest.raises(FieldError) as error:
        network({"uplink": text})
    assert error.value.path == "network.uplink"
    assert repr(token) in error.value.message


def test_shorthand_is_split_and_per_link_sections_override_what_they_name() -> None:
    up, down = network(
        {
            "rtt_ms": 100,
            "jitter_ms": 5,
            "distribution": "normal",
            "uplink": "loss 1%",
            "downlink": {"netem": "delay 30ms", "delay": {"mean_ms": 40}, "ordering": "none"},
        }
    )
    assert up.delay == DelayConfig("normal", 50.0, 5.0, 0.0, None)
    assert up.loss == LossConfig("random", 0.01)
    assert down.delay == DelayConfig("constant", 40.0, 0.0, 0.0, None)
    assert (down.ordering, down.transport, down.rto_ms, down.header_bytes) == (
        "none",
        "reliable",
        200.0,
        40,
    )


def test_network_level_netem_applies_to_both_links() -> None:
    up, down = network({"netem": "delay 20ms 2ms distribution pareto rate 10mbit"})
    assert up == down
    assert up.delay == DelayConfig("pareto", 20.0, 2.0, 0.0, None)
    assert up.bandwidth_mbps == 10.0


def test_explicit_fields_are_fractions_and_override_the_netem_string() -> None:
    up, _ = network(
        {
            "uplink": {
                "netem": "delay 10ms 1ms loss gemodel 1% 10% 70% 0.1%",
                "delay": {"correlation": 0.5},
                "loss": {"p": 0.02},
                "transport": "unreliable",
                "rto_ms": 150,
                "bandwidth_mbps": 5,
                "header_bytes": 0,
            }
        }
    )
    assert up == LinkConfig(
        delay=DelayConfig("uniform", 10.0, 1.0, 0.5, None),
        loss=LossConfig("gemodel", 0.02, 0.1, 0.7, 0.001),
        transport="unreliable",
        rto_ms=150.0,
        ordering="fifo",
        bandwidth_mbps=5.0,
        trace_file=None,
        header_bytes=0,
    )


def test_relative_files_resolve_against_base_dir() -> None:
    up, _ = network(
        {
            "uplink": {
                "delay": {"samples_file": "network_delay_samples_ms.txt"},
                "trace_file": "network_trace.mahi",
            }
        }
    )
    assert up.delay.distribution == "empirical"
    assert up.delay.samples_file == str(DATA / "network_delay_samples_ms.txt")
    assert up.trace_file == str(DATA / "network_trace.mahi")


@pytest.mark.parametrize(
    ("raw", "path"),
    [
        ({"uplink": {"bogus": 1}}, "network.uplink.bogus"),
        ({"uplink": {"loss": {"p": 1.5}}}, "network.uplink.loss.p"),
        (
            {"uplink": {"delay": {"samples_file": "missing.txt"}}},
            "network.uplink.delay.samples_file",
        ),
        (
            {"uplink": {"delay": {"distribution": "constant", "jitter_ms": 3}}},
            "network.uplink.delay",
        ),
        ({"uplink": {"transport": "udp"}}, "network.uplink.transport"),
        ({"rtt": 100}, "network.rtt"),
        ({"downlink": {"netem": "corrupt 1%"}}, "network.downlink.netem"),
    ],
)
def test_bad_network_fields_name_their_path(raw: object, path: str) -> None:
    with pytest.raises(FieldError) as error:
        network(raw)
    assert error.value.path == path


def test_empty_network_is_an_ideal_link() -> None:
    assert network(None) == (LinkConfig(), LinkConfig())


def test_outages_section() -> None:
    raw = {
        "mode": "drop",
        "sources": [
            {
                "kind": "poisson",
                "rate_hz": 0.2,
                "duration": {"distribution": "uniform", "low_ms": 30, "high_ms": 150},
            },
            {
                "kind": "poisson",
                "rate_hz": 0.1,
                "duration": {"distribution": "lognormal", "median_ms": 80, "sigma": 0.5},
            },
            {"kind": "poisson", "rate_hz": 0.1, "duration_ms": 60},
            {"kind": "list", "intervals": [{"start_s": 1.0, "duration_ms": 80}, [2.0, 50]]},
            {"kind": "periodic", "period_s": 10, "duration_ms": 100, "offset_s": 2},
            {"kind": "markov", "mean_good_s": 5, "mean_bad_ms": 200},
            {"kind": "trace", "file": "network_outages.txt"},
        ],
    }
    config = parse_outages(Fields(raw, "outages"), base_dir=DATA)
    assert config == OutagesConfig(
        mode="drop",
        sources=(
            OutageSourceConfig(
                "poisson", rate_hz=0.2, duration=DurationConfig("uniform", low_ms=30, high_ms=150)
            ),
            OutageSourceConfig(
                "poisson",
                rate_hz=0.1,
                duration=DurationConfig("lognormal", median_ms=80, sigma=0.5),
            ),
            OutageSourceConfig(
                "poisson", rate_hz=0.1, duration=DurationConfig("constant", value_ms=60)
            ),
            OutageSourceConfig("list", intervals=((1.0, 80.0), (2.0, 50.0))),
            OutageSourceConfig("periodic", period_s=10, duration_ms=100, offset_s=2),
            OutageSourceConfig("markov", mean_good_s=5, mean_bad_ms=200),
            OutageSourceConfig("trace", trace_file=str(DATA / "network_outages.txt")),
        ),
    )


def test_no_outages_by_default() -> None:
    assert parse_outages(Fields(None, "outages"), base_dir=DATA) == OutagesConfig("buffer", ())


@pytest.mark.parametrize(
    ("raw", "path"),
    [
        ({"mode": "hold"}, "outages.mode"),
        ({"sources": [{"kind": "gauss"}]}, "outages.sources[0].kind"),
        (
            {"sources": [{"kind": "periodic", "period_s": 0, "duration_ms": 5}]},
            "outages.sources[0].period_s",
        ),
        ({"sources": [{"kind": "list", "intervals": [[1.0]]}]}, "outages.sources[0].intervals[0]"),
        (
            {"sources": [{"kind": "markov", "mean_good_s": 5, "mean_bad_ms": 1, "x": 1}]},
            "outages.sources[0].x",
        ),
        (
            {
                "sources": [
                    {
                        "kind": "poisson",
                        "rate_hz": 1,
                        "duration": {"distribution": "uniform", "low_ms": 5, "high_ms": 1},
                    }
                ]
            },
            "outages.sources[0].duration.high_ms",
        ),
    ],
)
def test_bad_outage_fields_name_their_path(raw: object, path: str) -> None:
    with pytest.raises(FieldError) as error:
        parse_outages(Fields(raw, "outages"), base_dir=DATA)
    assert error.value.path == path


def test_a_bad_line_in_a_samples_file_is_reported_on_load(tmp_path: Path) -> None:
    (tmp_path / "samples.txt").write_text("# ms\n12.0\nabc\n")
    with pytest.raises(FieldError) as error:
        parse_network(
            Fields({"uplink": {"delay": {"samples_file": "samples.txt"}}}, "network"),
            base_dir=tmp_path,
        )
    assert error.value.path == "network.uplink.delay.samples_file"
    assert "samples.txt:3" in error.value.message
