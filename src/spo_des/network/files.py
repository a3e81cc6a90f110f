"""Readers for the text files a network can be configured with.

All three share one format rule: one record per line, ``#`` starts a comment, blank
lines are ignored; a bad line is reported with its file and line number.

A recorded trace can be long (a day of a 12 Mbit/s link is 86 M delivery
opportunities), so each file is read in two ways. The columns are first parsed at C
speed (pandas' tokenizer: 10 M lines in about a second, the values in one array); only
when that parse fails or its values break a rule does the line reader run, which is
the format's definition: it reads the file line by line and names the first bad line.
The fast parse takes a subset of what the line reader takes, to the same values (a
file it might read otherwise, one with a byte order mark, a ``+`` sign or a NUL, goes
to the line reader), so a file's values do not depend on which reader read them
(tests/test_network_files.py compares them). A file over :data:`MAX_LINES` lines or
:data:`MAX_BYTES` bytes is refused before it is parsed (docs/network.md).
"""

from __future__ import annotations

import csv
import os
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from spo_des.schema.fields import MAX_MAGNITUDE
from spo_des.schema.files import open_regular

#: The most lines a network file may hold (10 M: parsed in about a second).
MAX_LINES = 10_000_000
#: The most bytes a network file may hold (10 M lines of up to 25 characters).
MAX_BYTES = 256 * 1024 * 1024
#: Bytes the fast parse would read differently from the line reader (a ``+`` sign, a NUL).
_LINE_READER_BYTES = (b"+", b"\x00")
_BYTE_ORDER_MARK = b"\xef\xbb\xbf"
_BLOCK = 1 << 24


def _records(path: str | Path) -> Iterator[tuple[int, list[str]]]:
    with open_regular(path) as handle:
        for number, line in enumerate(handle, start=1):
            words = line.split("#", 1)[0].split()
            if words:
                yield number, words


def _fail(path: str | Path, number: int, message: str) -> ValueError:
    return ValueError(f"{path}:{number}: {message}")


def _survey(path: str | Path) -> bool:
    """Refuse a file over the limits (one ValueError naming them); True if the fast
    parse may read it (no byte it would read otherwise)."""
    lines, last = 0, b"\n"
    with open_regular(path, binary=True) as handle:
        size = os.fstat(handle.fileno()).st_size
        if size > MAX_BYTES:
            raise ValueError(
                f"{path}: {size:,} bytes, more than a network file may hold"
                f" ({MAX_BYTES:,} bytes and {MAX_LINES:,} lines; docs/network.md)"
            )
        plain = True
        while block := handle.read(_BLOCK):
            plain = plain and not (lines == 0 and block.startswith(_BYTE_ORDER_MARK))
            lines += block.count(b"\n")
            plain = plain and not any(byte in block for byte in _LINE_READER_BYTES)
            last = block[-1:]
    lines += last != b"\n"
    if lines > MAX_LINES:
        raise ValueError(
            f"{path}: {lines:,} lines, more than the {MAX_LINES:,} a network file may hold"
            " (docs/network.md)"
        )
    return plain


def _columns(path: str | Path, count: int, dtype: Any) -> list[np.ndarray] | None:
    """The file's ``count`` columns, parsed at C speed, one array each (the parser's own,
    not copies: a 10 M-line trace is held once); None when a record is not ``count``
    numbers that parse takes (the line reader then names the line)."""
    import pandas as pd

    options: dict[str, Any] = {
        "sep": r"\s+", "header": None, "comment": "#", "dtype": dtype, "engine": "c",
        "encoding": "utf-8", "encoding_errors": "strict", "quoting": csv.QUOTE_NONE,
        "na_filter": False, "skip_blank_lines": True, **_exact_floats(pd.__version__),
    }  # fmt: skip
    try:
        with open_regular(path, binary=True) as handle:  # pandas decodes (faster)
            frame = pd.read_csv(handle, **options)
    except (ValueError, OverflowError, pd.errors.ParserError, pd.errors.EmptyDataError):
        return None  # UnicodeDecodeError is a ValueError: the line reader reports it
    if frame.shape[1] != count or any(frame[c].dtype != np.dtype(dtype) for c in frame):
        return None
    return [frame[column].to_numpy() for column in frame]


def _exact_floats(version: str) -> dict[str, str]:
    """pandas' option for floats read as Python reads them (correctly rounded): before
    3.1 its default converter is not, and ``round_trip`` is; from 3.1 on there is one
    converter, correctly rounded, and the option is deprecated."""
    major, minor = (int(part) for part in version.split(".")[:2])
    return {} if (major, minor) >= (3, 1) else {"float_precision": "round_trip"}


def _in_range(values: np.ndarray) -> bool:
    return bool(np.all((values >= 0) & (values <= MAX_MAGNITUDE)))


def read_samples_ms(path: str | Path) -> np.ndarray:
    """Empirical delay samples (ms, one per line, ≥ 0)."""
    if _survey(path):
        columns = _columns(path, 1, np.float64)
        if columns is not None and columns[0].size and _in_range(columns[0]):
            return columns[0]
    return _samples_by_line(path)


def _samples_by_line(path: str | Path) -> np.ndarray:
    values = []
    for number, words in _records(path):
        try:
            value = float(words[0])
        except ValueError:
            raise _fail(path, number, f"expected a delay in ms, got {words[0]!r}") from None
        if len(words) != 1 or not 0 <= value <= MAX_MAGNITUDE:
            raise _fail(path, number, f"expected one delay in ms, ≥ 0 and ≤ {MAX_MAGNITUDE:g}")
        values.append(value)
    if not values:
        raise ValueError(f"{path}: no delay samples")
    return np.asarray(values, dtype=float)


def read_mahimahi(path: str | Path) -> np.ndarray:
    """A mahimahi trace: the millisecond of each 1500-byte delivery opportunity (int64)."""
    if _survey(path):
        columns = _columns(path, 1, np.int64)
        if columns is not None and columns[0].size:
            stamps = columns[0]
            if _in_range(stamps) and np.all(stamps[1:] >= stamps[:-1]) and stamps[-1] > 0:
                return stamps
    return np.asarray(_mahimahi_by_line(path), dtype=np.int64)


def _mahimahi_by_line(path: str | Path) -> list[int]:
    stamps: list[int] = []
    for number, words in _records(path):
        if len(words) != 1 or not (words[0].isascii() and words[0].isdigit()):
            raise _fail(path, number, f"expected one integer millisecond, got {' '.join(words)!r}")
        stamp = int(words[0])
        if stamp > MAX_MAGNITUDE:
            raise _fail(path, number, f"a timestamp must be ≤ {MAX_MAGNITUDE:g} ms")
        if stamps and stamp < stamps[-1]:
            raise _fail(path, number, "timestamps must not decrease")
        stamps.append(stamp)
    if not stamps or stamps[-1] <= 0:
        raise ValueError(f"{path}: a mahimahi trace needs a last timestamp > 0 (its period)")
    return stamps


def read_outage_trace(path: str | Path) -> list[tuple[float, float]]:
    """Recorded outages: ``start_s duration_ms`` per line."""
    if _survey(path):
        columns = _columns(path, 2, np.float64)
        if columns is not None and all(_in_range(column) for column in columns):
            starts, durations = columns
            return list(zip(starts.tolist(), durations.tolist(), strict=True))
    return _outages_by_line(path)


def _outages_by_line(path: str | Path) -> list[tuple[float, float]]:
    intervals = []
    for number, words in _records(path):
        try:
            start_s, duration_ms = (float(word) for word in words)
        except ValueError:
            raise _fail(path, number, "expected 'start_s duration_ms'") from None
        if not (0 <= start_s <= MAX_MAGNITUDE and 0 <= duration_ms <= MAX_MAGNITUDE):
            raise _fail(
                path, number, f"start_s and duration_ms must be ≥ 0 and ≤ {MAX_MAGNITUDE:g}"
            )
        intervals.append((start_s, duration_ms))
    return intervals
