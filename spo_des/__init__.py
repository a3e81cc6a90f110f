"""spo-des: a discrete-event simulator of cloud-robotic manipulation under network latency.

Heavy parts (PyBullet worlds, torch models, seaborn figures) load lazily, so importing
the package stays light.
"""

from __future__ import annotations

__version__ = "0.1.0"

__all__ = ["__version__"]
