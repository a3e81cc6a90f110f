"""The network files' readers: the fast column parse reads what the line reader reads.

Each reader parses a file's columns at C speed and falls back to the line reader (the
format's definition, which names a bad line) when that parse fails or a value breaks a
rule. Generated files mixing good records, bad ones, comments, blank lines, signs,
exponents, byte order marks and NULs must give the line reader's values, bit for bit,
or its error. A file over the limits is one error line naming them.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from spo_des.cli import main
from spo_des.network import files

TOKENS = ["0", "7", "12", "0012", "99999", "1000000000", "1000000001", "+5", "-3", "-0",
          "2.5", "1e3", "1E-2", ".5", "5.", "1_0", "nan", "inf", "NA", "x", "0x10",
          "\ufeff3", "3\x00", "١٢", "12345678901234567890", "4.000000000000000888"]  # fmt: skip
SEPARATORS = [" ", "\t", "  "]
ENDINGS = ["\n", "\r\n"]


@st.composite
def text_files(draw: st.DrawFn) -> bytes:
    """Lines of zero to three tokens, comments and blank lines, as UTF-8 bytes."""
    lines = []
    for _ in range(draw(st.integers(0, 12))):
        words = draw(st.lists(st.sampled_from(TOKENS), max_size=3))
        line = draw(st.sampled_from(SEPARATORS)).join(words)
        if draw(st.booleans()) and draw(st.integers(0, 4)) == 0:
            line += " # a note, 5 6"
        lines.append(line + draw(st.sampled_from(ENDINGS)))
    body = "".join(lines)
    if lines and draw(st.booleans()):
        body = body.rstrip("\r\n")  # no newline at the end
    return body.encode("utf-8")


def _same(fast, slow, path: Path) -> None:
    """Both give the same values (bit for bit) or the same error."""
    try:
        expected = slow(path)
    except ValueError as error:
        with pytest.raises(ValueError) as raised:
            fast(path)
        assert str(raised.value) == str(error)
        return
    got = fast(path)
    if isinstance(expected, np.ndarray):
        expected = np.asarray(expected)
        assert got.dtype == expected.dtype and got.shape == expected.shape
        assert got.tobytes() == expected.tobytes()
    else:
        assert got == expected
        assert all(type(v) is float for pair in got for v in pair)


READERS = {
    "samples": (files.read_samples_ms, files._samples_by_line),
    "mahimahi": (files.read_mahimahi, lambda p: np.asarray(files._mahimahi_by_line(p), np.int64)),
    "outages": (files.read_outage_trace, files._outages_by_line),
}


@pytest.mark.parametrize("kind", sorted(READERS))
@settings(max_examples=150, deadline=None)
@given(data=text_files())
def test_the_fast_parse_reads_what_the_line_reader_reads(kind, data, tmp_path_factory):
    path = tmp_path_factory.mktemp("files") / "network.txt"
    path.write_bytes(data)
    _same(*READERS[kind], path)


@pytest.mark.parametrize("kind", sorted(READERS))
def test_a_file_of_good_records_takes_the_fast_parse(kind, tmp_path, monkeypatch):
    """The fast parse really reads the usual file (the line reader is not called)."""
    rows = "0.5 20\n1.25 30\n" if kind == "outages" else "# header\n1\n2\n\n3  # last\n"
    path = tmp_path / "good.txt"
    path.write_text(rows)
    expected = READERS[kind][1](path)
    for name in ("_samples_by_line", "_mahimahi_by_line", "_outages_by_line"):
        monkeypatch.setattr(files, name, None)  # calling one would fail
    got = READERS[kind][0](path)
    assert np.array_equal(np.asarray(got), np.asarray(expected))


def test_a_trace_over_the_line_limit_is_one_line_and_status_2(tmp_path, capsys):
    trace = tmp_path / "long.mahi"
    trace.write_bytes(b"1\n" * (files.MAX_LINES + 1))
    scenario = tmp_path / "long.yaml"
    scenario.write_text(
        "task: stack_blocks\nnetwork:\n  uplink: {trace_file: long.mahi}\n"
        "strategies: {blocking: {}}\n"
    )
    assert main(["validate", str(scenario)]) == 2
    (line,) = capsys.readouterr().err.splitlines()
    assert line == (
        f"spo-des: error: {scenario}:3: network.uplink.trace_file: {trace}: 10,000,001 lines,"
        " more than the 10,000,000 a network file may hold (docs/network.md)"
    )
