"""Reading a YAML or JSON file a person wrote, with line numbers: `Checker` turns every mistake into one
MissionError line, `file:line: field: what is wrong (what is allowed)`. Missions and QGroundControl plans use it."""

from __future__ import annotations

import difflib
import math
from typing import Any

import yaml

NUM, INT, STR, BOOL = "number", "integer", "string", "boolean"


class MissionError(ValueError):
    """One line for a person: file:line: field: what is wrong (what is allowed)."""

    def __init__(self, path: str, line: int | None, where: str, what: str):
        self.path, self.line, self.where, self.what = path, line, where, what
        loc = f"{path}:{line}" if line else path
        super().__init__(f"{loc}: {where}: {what}" if where else f"{loc}: {what}")


_CONSTRUCTOR = yaml.constructor.SafeConstructor()


class Checker:
    """Typed reads of composed YAML nodes; each failure raises MissionError at the node's line."""

    def __init__(self, path: str):
        self.path = path

    def fail(self, node, where: str, what: str):
        line = node.start_mark.line + 1 if node is not None else None
        raise MissionError(self.path, line, where, what)

    def mapping(self, node, where: str, keys: dict[str, Any]) -> dict[str, tuple[Any, Any]]:
        if not isinstance(node, yaml.MappingNode):
            self.fail(node, where, f"expected a mapping of {', '.join(sorted(keys))}")
        out = {}
        for knode, vnode in node.value:
            key = knode.value
            if key not in keys:
                near = difflib.get_close_matches(key, list(keys), n=1)
                hint = f" (did you mean '{near[0]}'?)" if near else f" (allowed: {', '.join(sorted(keys))})"
                self.fail(knode, f"{where}.{key}" if where else key, f"unknown key '{key}'{hint}")
            if key in out:
                self.fail(knode, f"{where}.{key}" if where else key, "given twice")
            out[key] = (self.value(vnode, f"{where}.{key}" if where else key, keys[key]), vnode)
        return out

    def value(self, node, where: str, kind: Any):
        if kind is dict:
            if not isinstance(node, yaml.MappingNode):
                self.fail(node, where, "expected a mapping")
            return node
        if kind is list:
            if not isinstance(node, yaml.SequenceNode):
                self.fail(node, where, "expected a list")
            return node
        if not isinstance(node, yaml.ScalarNode):
            self.fail(node, where, f"expected a {kind}")
        v = _CONSTRUCTOR.construct_object(node)
        if kind == STR:
            if not isinstance(v, str):
                self.fail(node, where, f"expected text, got {node.value!r}")
            return v
        if kind == BOOL:
            if not isinstance(v, bool):
                self.fail(node, where, f"expected true or false, got {node.value!r}")
            return v
        if isinstance(v, bool) or not isinstance(v, int | float) or (kind == INT and not isinstance(v, int)):
            self.fail(node, where, f"expected {'an integer' if kind == INT else 'a number'}, got {node.value!r}")
        if not math.isfinite(v):
            self.fail(node, where, f"expected a finite number, got {node.value!r}")
        return float(v) if kind == NUM else int(v)

    def numbers(self, node, where: str, n: int | None = None) -> list[float]:
        if not isinstance(node, yaml.SequenceNode) or (n is not None and len(node.value) != n):
            self.fail(node, where, f"expected a list of {n} numbers" if n else "expected a list of numbers")
        return [self.value(x, f"{where}[{i}]", NUM) for i, x in enumerate(node.value)]
