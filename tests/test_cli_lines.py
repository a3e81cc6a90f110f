"""One clean line, exit status 2 and nothing written, for each bad input a newcomer met.

Every case goes through ``spo_des.cli.main`` as the command line does (argument errors
raise SystemExit(2) there, as from the shell); the line is checked whole.
"""

from __future__ import annotations

import socket
from pathlib import Path

import pytest
from helpers import ROOT

from spo_des.cli import main

HANDOVER = str(ROOT / "scenarios" / "handover.yaml")


def _one_line(capsys, argv: list[str]) -> str:
    """``main(argv)`` ends with status 2 and exactly one line on stderr (returned)."""
    capsys.readouterr()
    try:
        status = main(argv)
    except SystemExit as stop:
        status = stop.code
    assert status == 2
    captured = capsys.readouterr()
    lines = captured.err.splitlines()
    assert len(lines) == 1, captured.err
    assert captured.out == ""
    return lines[0]


def _entries(folder: Path) -> list[str]:
    return sorted(str(p.relative_to(folder)) for p in folder.rglob("*"))


def test_an_out_that_is_a_file_is_refused_before_any_work(tmp_path, capsys):
    regular = tmp_path / "regular_file"
    regular.write_text("mine")
    before = _entries(tmp_path)
    line = _one_line(capsys, ["run", HANDOVER, "--out", str(regular)])
    assert line == f"spo-des: error: --out {regular} is a file, not a folder"
    line = _one_line(capsys, ["run", HANDOVER, "--out", str(regular / "run")])
    assert line == f"spo-des: error: --out {regular / 'run'}: {regular} is a file, not a folder"
    assert _entries(tmp_path) == before and regular.read_text() == "mine"


@pytest.mark.skipif(not Path("/proc/self").is_dir(), reason="needs /proc (Linux)")
def test_an_out_where_no_folder_can_be_made_is_refused(capsys):
    line = _one_line(capsys, ["run", HANDOVER, "--out", "/proc/x"])
    assert line.startswith("spo-des: error: --out /proc/x: cannot create a folder in /proc: ")


@pytest.mark.parametrize("jobs", ["0", "-1", "two"])
def test_jobs_must_be_one_or_more(jobs, tmp_path, capsys):
    line = _one_line(capsys, ["run", HANDOVER, "--jobs", jobs, "--out", str(tmp_path / "x")])
    expected = (
        "expected a whole number, got 'two'" if jobs == "two" else f"expected 1 or more, got {jobs}"
    )
    assert line == f"spo-des run: error: argument --jobs: {expected} (see spo-des run --help)"
    assert not (tmp_path / "x").exists()


@pytest.mark.parametrize(
    ("netem", "message"),
    [
        ("delay 75 parsecs", "bad token 'parsecs': unknown time unit after 75 (a time is one "
                             "token, as in 75ms)"),
        ("delay 75 ms", "bad token 'ms': a unit is written with its number, as in 75ms"),
        ("delay 75ms 15 msec", "bad token 'msec': a unit is written with its number, as in 15msec"),
        ("rate 20 mbit", "bad token 'mbit': a unit is written with its number, as in 20mbit"),
        ("delay 75ms sometimes", "bad token 'sometimes': not a supported netem option"),
    ],
)  # fmt: skip
def test_a_netem_unit_apart_from_its_number_is_named(netem, message, tmp_path, capsys):
    scenario = tmp_path / "mynet.yaml"
    scenario.write_text(f'task: stack_blocks\nnetwork:\n  uplink: "{netem}"\n')
    line = _one_line(capsys, ["validate", str(scenario)])
    assert line == f"spo-des: error: {scenario}:3: network.uplink: {message}"


def test_a_bare_time_before_an_option_is_still_microseconds():
    """tc's reading, unchanged: ``delay 75`` is 75 µs when an option follows."""
    from spo_des.network.netem import parse_netem

    assert parse_netem("delay 75 loss 1%", "x")["mean_ms"] == pytest.approx(0.075)


def _refused_port() -> str:
    """A loopback port nothing listens on (bound once to find it, then closed)."""
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    return f"tcp://127.0.0.1:{port}"


def test_live_against_a_refused_connection_says_so_at_once(tmp_path, capsys):
    """No 30 s wait for a hello no server will answer, and no run folder."""
    address = _refused_port()
    out = tmp_path / "live"
    line = _one_line(capsys, ["live", HANDOVER, "--server", address, "--out", str(out)])
    assert line == (
        f"spo-des: error: the cloud server at {address} refused the connection"
        " (is spo-des serve running there?)"
    )
    assert not out.exists()
