"""Hostile scenario files through ``spo-des validate``: exit 2 and one exact line each.

Recursive aliases, alias bombs, pathological nesting, exponent numbers out of a
field's range, and paths naming things that are not regular files (a FIFO, a device,
a directory) once crashed the loader, hung it or misreported; each must now give the
house error ``file:line: field: what was expected``.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
from helpers import ROOT

from spo_des.cli import main
from spo_des.scenario import dump_scenario, load_scenario
from spo_des.scenario.loader import MAX_DEPTH, MAX_VALUES

TASK = "task: stack_blocks\n"


def billion_laughs(levels: int = 9, fan_out: int = 10) -> str:
    lines = ['l0: &l0 ["lol"]']
    for level in range(1, levels + 1):
        aliases = ", ".join([f"*l{level - 1}"] * fan_out)
        lines.append(f"l{level}: &l{level} [{aliases}]")
    return "\n".join(lines) + "\n"


def validate(path: Path, capsys: pytest.CaptureFixture[str], *extra: str) -> tuple[int, str]:
    status = main(["validate", str(path), *extra])
    lines = capsys.readouterr().err.splitlines()
    assert len(lines) == 1, lines
    return status, lines[0]


HOSTILE = {
    "recursive-alias": (
        "a: &a [*a]\n",
        "1: a[0]: recursive YAML alias: a value cannot contain itself",
    ),
    "recursive-merge": ("a: &a {<<: *a}\n", "1: a: recursive YAML merge (<<)"),
    "deep-flow": (
        "x: " + "[" * 10_000 + "]" * 10_000 + "\n",
        f"1: nested more than {MAX_DEPTH} levels deep (mappings and lists)",
    ),
    "deep-unclosed": (
        "x: " + "[" * 10_000 + "\n",
        f"1: nested more than {MAX_DEPTH} levels deep (mappings and lists)",
    ),
    "deep-block": (
        "".join(f"{'  ' * i}k{i}:\n" for i in range(200)),
        f"{MAX_DEPTH + 1}: nested more than {MAX_DEPTH} levels deep (mappings and lists)",
    ),
    "alias-bomb": (
        billion_laughs(),
        f"1: l4[8][3][6][1][0]: the document holds more than {MAX_VALUES:,} values "
        "once its aliases are expanded",
    ),
    "replicates-1e9": (
        TASK + "replicates: 1e9\n",
        "2: replicates: expected an integer ≤ 100000, got 1000000000",
    ),
    "replicates-2.5e0": (
        TASK + "replicates: 2.5e0\n",
        "2: replicates: expected an integer, got the number 2.5",
    ),
    "rtt-1e308": (
        TASK + "network: {rtt_ms: 1e308}\n",
        "2: network.rtt_ms: expected a number of magnitude ≤ 1e+09, got 1e+308",
    ),
    "rtt-1e999": (
        TASK + "network: {rtt_ms: 1e999}\n",
        "2: network.rtt_ms: expected a finite number, got inf",
    ),
    "rtt-huge-integer": (
        TASK + "network: {rtt_ms: 1" + "0" * 400 + "}\n",
        "2: network.rtt_ms: expected a number of magnitude ≤ 1e+09, got 1e+400",
    ),
    "rtt-quoted": (
        TASK + "network: {rtt_ms: '1e2'}\n",
        "2: network.rtt_ms: expected a number, got the string '1e2' "
        "(write a number without quotes, e.g. 1e-9, 2.5e3 or 1000)",
    ),
    "netem-1e999": (
        TASK + "network: {netem: 'delay 1e999ms'}\n",
        "2: network.netem: bad token '1e999ms': numbers must be ≤ 1e+09",
    ),
    "period-rounds-to-zero": (
        TASK + "outages: {sources: [{kind: periodic, period_s: 1e-9, duration_ms: 1}]}\n",
        "2: outages.sources[0].period_s: expected a number ≥ 0.001, got 1e-09",
    ),
    "control-character": (
        TASK + 'name: "\x01"\n',
        "2: YAML syntax error: character #x0001 is not allowed in YAML",
    ),
}


@pytest.mark.parametrize("name", sorted(HOSTILE))
def test_hostile_file_gets_one_line_and_status_2(
    name: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    text, expected = HOSTILE[name]
    path = tmp_path / f"{name}.yaml"
    path.write_text(text)
    assert validate(path, capsys) == (2, f"spo-des: error: {path}:{expected}")


def test_the_alias_bomb_file_is_the_small_one_of_the_report() -> None:
    assert len(billion_laughs().encode()) < 600


def test_bytes_that_are_not_utf8_are_named_with_their_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "latin1.yaml"
    path.write_bytes(TASK.encode() + "description: café\n".encode("latin-1"))
    expected = f"spo-des: error: {path}:2: not UTF-8 text: byte 0xe9 (invalid continuation byte)"
    assert validate(path, capsys) == (2, expected)


def test_exponent_numbers_are_read_as_numbers(tmp_path: Path) -> None:
    path = tmp_path / "exponents.yaml"
    path.write_text(
        TASK + "replicates: 2e0\nnetwork: {rtt_ms: 1.5E2, jitter_ms: 25e-1}\n"
        "outages: {sources: [{kind: poisson, rate_hz: 1e-9, duration_ms: -0.0e3}]}\n"
    )
    scenario = load_scenario(path)
    assert scenario.replicates == 2
    assert scenario.network.uplink.delay.mean_ms == 75.0
    assert scenario.network.uplink.delay.jitter_ms == 2.5
    assert scenario.outages.sources[0].rate_hz == 1e-9


def test_an_exponent_in_an_override_is_a_number(capsys: pytest.CaptureFixture[str]) -> None:
    handover = str(ROOT / "scenarios" / "handover.yaml")
    status = main(["validate", handover, "--set", "replicates=1e9"])
    err = capsys.readouterr().err.strip()
    assert (status, err) == (
        2,
        "spo-des: error: --set: replicates: expected an integer ≤ 100000, got 1000000000",
    )


def trace_scenario(tmp_path: Path, target: str) -> Path:
    path = tmp_path / "trace.yaml"
    path.write_text(TASK + f"network:\n  uplink: {{trace_file: {target}}}\n")
    return path


def test_a_device_as_trace_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = trace_scenario(tmp_path, "/dev/zero")
    expected = (
        f"spo-des: error: {path}:3: network.uplink.trace_file: "
        "/dev/zero is a character device, not a regular file"
    )
    assert validate(path, capsys) == (2, expected)


def test_a_directory_as_file_fields(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "folder").mkdir()
    path = tmp_path / "outage.yaml"
    path.write_text(TASK + "outages:\n  sources:\n    - {kind: trace, file: folder}\n")
    expected = (
        f"spo-des: error: {path}:4: outages.sources[0].file: "
        f"{tmp_path / 'folder'} is a directory, not a regular file"
    )
    assert validate(path, capsys) == (2, expected)
    assert validate(tmp_path / "folder", capsys) == (
        2,
        f"spo-des: error: {tmp_path / 'folder'}: is a directory, not a scenario file",
    )


def _cli(*args: str) -> subprocess.CompletedProcess[str]:
    # A subprocess with a generous timeout: a loader that blocked on the FIFO would
    # hang this test forever instead of failing it.
    return subprocess.run(
        [sys.executable, "-m", "spo_des.cli", *args],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=120,
    )


def error_lines(result: subprocess.CompletedProcess[str]) -> str:
    """The CLI's error lines (PyBullet prints its build time on import)."""
    return "\n".join(x for x in result.stderr.splitlines() if x.startswith("spo-des"))


def test_a_fifo_is_refused_without_blocking(tmp_path: Path) -> None:
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    result = _cli("validate", str(fifo))
    assert (result.returncode, error_lines(result)) == (
        2,
        f"spo-des: error: {fifo}: is a named pipe (FIFO), not a scenario file",
    )
    path = trace_scenario(tmp_path, str(fifo))
    result = _cli("validate", str(path))
    assert (result.returncode, error_lines(result)) == (
        2,
        f"spo-des: error: {path}:3: network.uplink.trace_file: "
        f"{fifo} is a named pipe (FIFO), not a regular file",
    )


@pytest.mark.parametrize(
    ("field", "content", "problem"),
    [
        ("outage", "inf 10\n", "1: start_s and duration_ms must be ≥ 0 and ≤ 1e+09"),
        ("outage", "0 nan\n", "1: start_s and duration_ms must be ≥ 0 and ≤ 1e+09"),
        ("samples", "1e999\n", "1: expected one delay in ms, ≥ 0 and ≤ 1e+09"),
        ("trace", "5\n1" + "0" * 30 + "\n", "2: a timestamp must be ≤ 1e+09 ms"),
        ("trace", "²\n", "1: expected one integer millisecond, got '²'"),
    ],
)
def test_numbers_in_network_files_are_bounded_on_load(
    field: str, content: str, problem: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    data = tmp_path / "data.txt"
    data.write_text(content)
    section, line = {
        "outage": ("outages:\n  sources:\n    - {kind: trace, file: data.txt}\n", 4),
        "samples": ("network:\n  uplink:\n    delay: {samples_file: data.txt}\n", 4),
        "trace": ("network:\n  uplink: {trace_file: data.txt}\n", 3),
    }[field]
    path = tmp_path / "scenario.yaml"
    path.write_text(TASK + section)
    dotted = {
        "outage": "outages.sources[0].file",
        "samples": "network.uplink.delay.samples_file",
        "trace": "network.uplink.trace_file",
    }[field]
    status, line_text = validate(path, capsys)
    assert (status, line_text) == (2, f"spo-des: error: {path}:{line}: {dotted}: {data}:{problem}")


def test_a_string_that_reads_as_a_number_survives_the_resolved_dump(tmp_path: Path) -> None:
    # Written in quotes it is a string; the dump must quote it too, or it would read
    # back as the number 100000.0 now that exponent forms are numbers.
    path = tmp_path / "quoted.yaml"
    path.write_text(TASK + "description: '1e5'\nsweep: {network.rtt_ms: [1e1, 2.5E1]}\n")
    scenario = load_scenario(path)
    again = tmp_path / "resolved.yaml"
    again.write_text(dump_scenario(scenario))
    reloaded = load_scenario(again)
    assert reloaded.description == "1e5"
    assert reloaded.resolved == scenario.resolved
    assert [point.values for point in reloaded.points()] == [
        {"network.rtt_ms": 10.0},
        {"network.rtt_ms": 25.0},
    ]


def test_merge_keys_are_overridden_by_the_keys_written_beside_them(tmp_path: Path) -> None:
    path = tmp_path / "merge.yaml"
    path.write_text(
        TASK + "network:\n"
        "  uplink: &link {delay: {mean_ms: 20}, rto_ms: 100}\n"
        "  downlink: {<<: *link, rto_ms: 300}\n"
    )
    network = load_scenario(path).network
    assert (network.uplink.rto_ms, network.uplink.delay.mean_ms) == (100.0, 20.0)
    assert (network.downlink.rto_ms, network.downlink.delay.mean_ms) == (300.0, 20.0)
