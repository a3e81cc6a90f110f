"""The docs' field tables (docs/scenarios.md) and ``spo-des list``'s fields, written from
the sections' declarations.

Each section's fields are declared once, with their defaults and meanings, on its
dataclass (``schema.settings``); a test keeps the tables in docs/scenarios.md equal to
``field_tables()``. A new section is added here, in the order the docs show it.
"""

from __future__ import annotations

import textwrap

from spo_des.scenario.scenario import TopLevel
from spo_des.scenario.sections import (
    CloudConfig,
    ControlConfig,
    DriftConfig,
    EdgeConfig,
    ModelConfig,
    PhysicsConfig,
    ReportConfig,
)
from spo_des.schema.settings import field_listing, field_table

#: (the docs' name of the table, the section's dataclass), as docs/scenarios.md orders them.
FIELD_TABLES: tuple[tuple[str, type], ...] = (
    ("top", TopLevel),
    ("control", ControlConfig),
    ("physics", PhysicsConfig),
    ("cloud", CloudConfig),
    ("model", ModelConfig),
    ("edge", EdgeConfig),
    ("drift", DriftConfig),
    ("report", ReportConfig),
)


def field_tables() -> dict[str, str]:
    """Every documented section's table, by name."""
    return {name: field_table(cls) for name, cls in FIELD_TABLES}


def fields_listing(width: int = 100) -> str:
    """Every documented section's ``field=default`` items, one wrapped paragraph each."""
    paragraphs = []
    for name, cls in FIELD_TABLES:
        text = ", ".join(field_listing(cls))
        head = f"  {name:<10}"
        paragraphs.append(
            textwrap.fill(text, width, initial_indent=head, subsequent_indent=" " * len(head))
        )
    return "\n".join(paragraphs)
