"""spo-des: a discrete-event simulator of cloud-robotic manipulation under network latency.

From Python: ``spo_des.run(...)`` and ``spo_des.load_scenario(...)`` (``spo_des.api``);
your own strategy subclasses ``spo_des.Strategy`` (docs/extending.md). Heavy parts
(PyBullet worlds, torch models, seaborn figures) load lazily, so importing the package
stays light: each name below is imported on first use.
"""

from __future__ import annotations

from importlib import import_module
from typing import Any

__version__ = "0.1.0"

#: Public name → the module that defines it.
_EXPORTS = {
    "run": "spo_des.api",
    "load_scenario": "spo_des.api",
    "Results": "spo_des.api",
    "Strategy": "spo_des.strategies.base",
    "Decision": "spo_des.strategies.base",
    "RequestSpec": "spo_des.strategies.base",
    "EdgeView": "spo_des.strategies.base",
    "Counters": "spo_des.sim.counters",
    "param": "spo_des.strategies.params",
    "ParamError": "spo_des.strategies.params",
    "NoParams": "spo_des.strategies.params",
    "Policy": "spo_des.models.protocols",
    "WorldModel": "spo_des.models.protocols",
    "ScenarioError": "spo_des.scenario.errors",
}

__all__ = ["__version__", *_EXPORTS]


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'spo_des' has no attribute {name!r}")
    value = getattr(import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(__all__)
