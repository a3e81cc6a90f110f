"""A section's fields declared once: default, bounds and meaning on the dataclass field.

A scenario section is a frozen dataclass. Each field is declared with :func:`setting`
(or is itself a section dataclass, read from the nested mapping of its name), and that
declaration is the field's only default: :func:`read_section` reads a mapping by it,
:func:`field_table` writes the docs' table from it (docs/scenarios.md, design.md §6.1)
and :func:`field_listing` the lines ``spo-des list`` prints.
A parser call never passes a default of its own; ``tests/test_scenario_defaults.py``
checks that.

The annotation says what a file may write: ``float``, ``int``, ``bool``, ``str`` (with
``choices``), one of these ``| None`` (absent or null reads as None), or a nested section.
Anything else (a list with its own rules, a value checked against another field) names
its reader with ``read=``, or is read by the section's parser and handed in (``given``).
"""

from __future__ import annotations

import dataclasses
import functools
import typing
from collections.abc import Callable, Iterator
from typing import Any, TypeVar

from spo_des.schema.fields import Fields

SETTING = "spo_des.setting"

T = TypeVar("T")
#: A field's own reader: ``read(fields, name, default)`` returns the checked value.
Reader = Callable[[Fields, str, Any], Any]


@dataclasses.dataclass(frozen=True)
class Setting:
    """What :func:`setting` records beside a field's default."""

    doc: str
    min: float | None = None
    max: float | None = None
    min_exclusive: bool = False
    choices: tuple[str, ...] | None = None
    default_doc: str | None = None  # the default in words, when it is computed
    read: Reader | None = None


def setting(
    default: Any = dataclasses.MISSING,
    doc: str = "",
    *,
    min: float | None = None,
    max: float | None = None,
    min_exclusive: bool = False,
    choices: tuple[str, ...] | None = None,
    default_doc: str | None = None,
    read: Reader | None = None,
) -> Any:
    """A scenario field: its default (none: the field is required), a one-line meaning
    (Markdown, as the docs' table shows it), and what values are allowed."""
    spec = Setting(doc, min, max, min_exclusive, choices, default_doc, read)
    return dataclasses.field(default=default, metadata={SETTING: spec})


def internal(default: Any) -> Any:
    """A field that is no scenario field (set by the parser, e.g. where a value was written):
    neither read, nor compared, nor in the docs."""
    return dataclasses.field(default=default, compare=False, metadata={SETTING: None})


def _is_setting(field: dataclasses.Field[Any]) -> bool:
    return field.init and not (SETTING in field.metadata and field.metadata[SETTING] is None)


def spec_of(field: dataclasses.Field[Any]) -> Setting:
    """The field's declaration (a nested section declares nothing: an empty one)."""
    found = field.metadata.get(SETTING)
    return found if isinstance(found, Setting) else Setting("")


def default_of(cls: type, name: str) -> Any:
    """The declared default of ``cls.name`` (``dataclasses.MISSING`` if it is required)."""
    return _default(_fields(cls)[name])


def _default(field: dataclasses.Field[Any]) -> Any:
    if field.default_factory is not dataclasses.MISSING:
        return field.default_factory()
    return field.default


@functools.cache
def _fields(cls: type) -> dict[str, dataclasses.Field[Any]]:
    return {field.name: field for field in dataclasses.fields(cls)}


@functools.cache
def _hints(cls: type) -> dict[str, Any]:
    return typing.get_type_hints(cls)


def _section_type(hint: Any) -> type | None:
    """The section dataclass ``hint`` names, alone or ``| None``; else None."""
    args = [a for a in typing.get_args(hint) if a is not type(None)] or [hint]
    if len(args) == 1 and isinstance(args[0], type) and dataclasses.is_dataclass(args[0]):
        return args[0]
    return None


def read_field(cls: type, fields: Fields, name: str) -> Any:
    """Read ``name`` from ``fields`` as ``cls`` declares it."""
    field = _fields(cls)[name]
    return _read(fields, field, _hints(cls)[name])


def _read(fields: Fields, field: dataclasses.Field[Any], hint: Any) -> Any:
    spec, name = spec_of(field), field.name
    default = _default(field)
    if spec.read is not None:
        return spec.read(fields, name, default)
    section = _section_type(hint)
    if section is not None:
        if default is None and fields.value(name, None) is None:
            return None  # an optional section, absent or null
        return read_section(section, fields.mapping(name))
    given = () if default is dataclasses.MISSING else (default,)
    if default is None:
        return _read_optional(fields, name, hint, spec)
    if hint is bool:
        return fields.boolean(name, *given)
    if hint is int:
        low, high = _int(spec.min), _int(spec.max)
        return fields.integer(name, *given, min=low, max=high)
    if hint is float:
        return fields.number(
            name, *given, min=spec.min, max=spec.max, min_exclusive=spec.min_exclusive
        )
    if hint is str:
        return fields.string(name, *given, choices=spec.choices)
    raise TypeError(f"{name}: {hint!r} needs a reader of its own (setting(read=...))")


def _read_optional(fields: Fields, name: str, hint: Any, spec: Setting) -> Any:
    """A field whose default is None: absent or null reads as None."""
    if spec.min_exclusive:
        raise TypeError(f"{name}: an optional number takes min, not min_exclusive")
    args = set(typing.get_args(hint)) - {type(None)}
    if args == {float}:
        return fields.optional_number(name, min=spec.min, max=spec.max)
    if args == {int}:
        return fields.optional_integer(name, min=_int(spec.min), max=_int(spec.max))
    if args == {str}:
        return fields.optional_string(name)
    raise TypeError(f"{name}: {hint!r} needs a reader of its own (setting(read=...))")


def _int(bound: float | None) -> int | None:
    return None if bound is None else int(bound)


def read_values(cls: type, fields: Fields, **given: Any) -> dict[str, Any]:
    """Every field of ``cls`` not in ``given``, read in declaration order."""
    hints = _hints(cls)
    values = {}
    for field in dataclasses.fields(cls):
        if _is_setting(field) and field.name not in given:
            values[field.name] = _read(fields, field, hints[field.name])
    return values


def read_section(cls: type[T], fields: Fields, **given: Any) -> T:
    """The section ``cls`` from ``fields``: its declared fields read, ``given`` ones as
    they are; then any key it does not know is an error (``Fields.finish``)."""
    values = read_values(cls, fields, **given)
    fields.finish()
    return cls(**values, **given)


def _text(value: Any) -> str:
    """A default as YAML writes it."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if value is None:
        return "null"
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, (tuple, list)):
        return "[" + ", ".join(_text(item) for item in value) + "]"
    if value == "":
        return '""'
    return str(value)


def _rows(cls: type, prefix: str) -> Iterator[tuple[str, str, str]]:
    hints = _hints(cls)
    for field in dataclasses.fields(cls):
        if not _is_setting(field):
            continue
        spec, name = spec_of(field), prefix + field.name
        section = _section_type(hints[field.name])
        if section is not None and spec.read is None and not spec.doc:
            yield from _rows(section, name + ".")
            continue
        default = _default(field)
        if spec.default_doc is not None:
            shown = spec.default_doc
        elif default is dataclasses.MISSING:
            shown = "**required**"
        else:
            shown = f"`{_text(default)}`"
        yield name, shown, spec.doc
        if section is not None and spec.read is None:
            yield from _rows(section, name + ".")


def field_listing(cls: type) -> list[str]:
    """``name=default`` of every field, as ``spo-des list`` prints them (a default
    described in words, or a required field, in parentheses)."""
    items = []
    for name, shown, _ in _rows(cls, ""):
        plain = shown.replace("`", "").replace("**", "")
        simple = shown.startswith("`") and shown.endswith("`") and shown.count("`") == 2
        items.append(f"{name}={plain}" if simple else f"{name}=({plain})")
    return items


def field_table(cls: type, prefix: str = "") -> str:
    """The docs' table of a section: one row per field, nested sections' fields dotted."""
    lines = ["| field | default | meaning |", "|---|---|---|"]
    lines += [f"| `{name}` | {shown} | {doc} |" for name, shown, doc in _rows(cls, prefix)]
    return "\n".join(lines)
