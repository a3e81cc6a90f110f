"""PyBullet, imported here and only here, without its build-time banner.

The C module writes ``pybullet build time: …`` to file descriptor 2 when it is first
imported, in every process that imports it (each spawned worker too), so every error
message of the tool would start with it. The descriptor is pointed at the null device
for the import alone (design.md §1.2: one place every import of pybullet goes through;
tests/test_quiet_output.py keeps it the only one).
"""

from __future__ import annotations

import contextlib
import importlib
import os
import sys
from collections.abc import Iterator
from types import ModuleType


@contextlib.contextmanager
def _stderr_descriptor_silenced() -> Iterator[None]:
    """File descriptor 2 on the null device while the block runs (a no-op where it
    cannot be redirected, e.g. a process started with descriptor 2 closed)."""
    sys.stderr.flush()
    try:
        saved = os.dup(2)
    except OSError:
        yield
        return
    try:
        null = os.open(os.devnull, os.O_WRONLY)
        try:
            os.dup2(null, 2)
        finally:
            os.close(null)
        yield
    finally:
        os.dup2(saved, 2)
        os.close(saved)


def _import_pybullet() -> ModuleType:
    if "pybullet" in sys.modules:  # imported already (and its banner already written)
        return sys.modules["pybullet"]
    with _stderr_descriptor_silenced():
        return importlib.import_module("pybullet")


pb = _import_pybullet()


def data_path() -> str:
    """The folder of the URDFs that ship with PyBullet (``pybullet_data``)."""
    import pybullet_data

    return str(pybullet_data.getDataPath())
