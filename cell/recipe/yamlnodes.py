"""YAML with line numbers: load a document keeping each value's position, so a validation error
can name the field *and* the line ("recipes/emblem.yaml:14: captures[2].yaw_deg: ...")."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import yaml


class SchemaError(ValueError):
    """A document does not follow its schema. ``errors`` holds every problem found."""

    def __init__(self, source: str, errors: list[str]) -> None:
        super().__init__(f"{source}: {len(errors)} problem(s):\n  " + "\n  ".join(errors))
        self.source = source
        self.errors = errors


@dataclass
class Node:
    """A YAML value with where it was: ``value`` is plain Python (dicts of Nodes, lists of Nodes,
    or a scalar), ``line`` is 1-based."""

    value: Any
    line: int

    def plain(self) -> Any:
        if isinstance(self.value, dict):
            return {k: v.plain() for k, v in self.value.items()}
        if isinstance(self.value, list):
            return [v.plain() for v in self.value]
        return self.value


def _convert(node: yaml.Node, source: str, seen: set[int]) -> Node:
    line = node.start_mark.line + 1
    if isinstance(node, yaml.MappingNode | yaml.SequenceNode):
        # An alias (*name) makes the composer hand back the anchored node again: a recursive
        # one would never end, a nested one grows exponentially ("billion laughs").
        if id(node) in seen:
            raise SchemaError(
                source, [f"line {line}: a YAML alias repeats a mapping or list; write it out"]
            )
        seen.add(id(node))
    if isinstance(node, yaml.MappingNode):
        out: dict[str, Node] = {}
        for key_node, value_node in node.value:
            key = _scalar(key_node, source)
            if not isinstance(key, str):
                raise SchemaError(
                    source, [f"line {key_node.start_mark.line + 1}: keys must be text"]
                )
            if key in out:
                raise SchemaError(
                    source, [f"line {key_node.start_mark.line + 1}: duplicate key {key!r}"]
                )
            out[key] = _convert(value_node, source, seen)
        return Node(out, line)
    if isinstance(node, yaml.SequenceNode):
        return Node([_convert(v, source, seen) for v in node.value], line)
    return Node(_scalar(node, source), line)


def _scalar(node: yaml.Node, source: str) -> Any:
    """A node's plain value by PyYAML's safe constructors, which raise more than YAMLError on
    some tagged values (``!!timestamp x`` is an AttributeError inside PyYAML)."""
    try:
        return yaml.safe_load(yaml.serialize(node))
    except Exception as exc:
        line = node.start_mark.line + 1
        raise SchemaError(source, [f"line {line}: not valid YAML: {exc}"]) from exc


def load(text: str, source: str) -> Node:
    try:
        root = yaml.compose(text, Loader=yaml.SafeLoader)
        if root is None:
            raise SchemaError(source, ["the document is empty"])
        return _convert(root, source, set())
    except yaml.YAMLError as exc:  # also a scalar's tag or value, read while converting
        raise SchemaError(source, [f"not valid YAML: {exc}"]) from exc
    except RecursionError:
        raise SchemaError(source, ["not valid YAML: nested too deeply"]) from None
