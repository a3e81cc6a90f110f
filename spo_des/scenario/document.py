"""Reading a scenario file into plain data while remembering the line of every field.

``yaml.safe_load`` forgets where values were written, so the file is composed into
nodes first and built into dicts, lists and scalars here, recording each field's line
on the way. Duplicate keys are errors: YAML would keep the last one silently.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml

from spo_des.scenario.errors import ScenarioError
from spo_des.scenario.fields import join

#: Tags of the plain data a scenario holds; anything else (``!!python/...``, ``!!set``) is refused.
_PLAIN_TAGS = frozenset(
    f"tag:yaml.org,2002:{name}"
    for name in ("map", "seq", "str", "int", "float", "bool", "null", "timestamp")
)

#: Path under which the line of the document itself is recorded (the top mapping).
TOP = "<top>"


def read_document(path: Path, source: str) -> tuple[Any, dict[str, int]]:
    """The document in ``path`` and the 1-based line of each dotted field path."""
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ScenarioError(source, "", None, "no such scenario file") from None
    except (OSError, UnicodeDecodeError) as error:
        raise ScenarioError(source, "", None, f"cannot be read: {error}") from None
    return parse_yaml(text, source)


def parse_yaml(text: str, source: str) -> tuple[Any, dict[str, int]]:
    """Parse YAML text safely (no arbitrary tags), keeping the line of every field."""
    loader = yaml.SafeLoader(text)
    try:
        node = loader.get_single_node()
        if node is None:
            return None, {}
        lines = {TOP: node.start_mark.line + 1}
        return _Builder(loader, source, lines).build(node, ""), lines
    except yaml.MarkedYAMLError as error:
        mark = error.problem_mark or error.context_mark
        line = mark.line + 1 if mark is not None else None
        problem = error.problem or error.context or "not valid YAML"
        raise ScenarioError(source, "", line, f"YAML syntax error: {problem}") from None
    except yaml.YAMLError as error:
        raise ScenarioError(source, "", None, f"YAML syntax error: {error}") from None
    finally:
        loader.dispose()


class _Builder:
    """Turns composed nodes into plain data, recording the line of each field."""

    def __init__(self, loader: yaml.SafeLoader, source: str, lines: dict[str, int]) -> None:
        self.loader = loader
        self.source = source
        self.lines = lines

    def build(self, node: yaml.Node, path: str) -> Any:
        if node.tag not in _PLAIN_TAGS:
            line = node.start_mark.line + 1
            raise ScenarioError(
                self.source, path or TOP, line, f"YAML tag {node.tag!r} is not allowed here"
            )
        if isinstance(node, yaml.MappingNode):
            return self.mapping(node, path)
        if isinstance(node, yaml.SequenceNode):
            items = []
            for index, item in enumerate(node.value):
                child = join(path, index)
                self.lines[child] = item.start_mark.line + 1
                items.append(self.build(item, child))
            return items
        return self.loader.construct_object(node, deep=True)

    def mapping(self, node: yaml.MappingNode, path: str) -> dict[Any, Any]:
        self.loader.flatten_mapping(node)  # resolves `<<: *anchor` merge keys
        result: dict[Any, Any] = {}
        for key_node, value_node in node.value:
            line = key_node.start_mark.line + 1
            if not isinstance(key_node, yaml.ScalarNode):
                raise ScenarioError(self.source, path or TOP, line, "keys must be plain names")
            key = self.loader.construct_object(key_node)
            child = join(path, key if isinstance(key, str) else str(key))
            if key in result:
                first = self.lines[child]
                raise ScenarioError(
                    self.source, child, line, f"duplicate key (first written on line {first})"
                )
            self.lines[child] = line
            result[key] = self.build(value_node, child)
        return result
