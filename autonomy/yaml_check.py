"""Reading a YAML or JSON file a person wrote, with line numbers: `Checker` turns every mistake into one
MissionError line, `file:line: field: what is wrong (what is allowed)`. Missions and QGroundControl plans use it.

A hostile file gets the same one line: `read_text` reads a regular file only and at most `limit` bytes (a
directory, /dev/zero or a pipe is refused before it is read), `compose` refuses nesting deeper than MAX_NESTING
and more than MAX_ALIASES aliases before the recursive composer can blow the stack, every field is type-checked
(a key must be plain text; a number finite and within MAVLink's float32), and what the file said is echoed
shortened and with its control characters escaped, so a message stays one line of bounded length.
"""

from __future__ import annotations

import difflib
import math
import os
import re
import stat
from typing import Any

import yaml

NUM, INT, STR, BOOL = "number", "integer", "string", "boolean"
MAX_NESTING = 32  # levels of lists and mappings (a mission needs 5, a plan 4)
MAX_ALIASES = 1000  # YAML aliases (*name) in one file
FLOAT32_MAX = 3.4028234663852886e38  # every number may end up packed as a MAVLink float
INT32_MAX = 2 ** 31 - 1
SHOWN_CHARS = 60  # what a message quotes of a name or value, at most
PATH_CHARS = 400  # what a message shows of a path, at most
_CONTROL = re.compile(r"[\x00-\x1f\x7f-\x9f\u2028\u2029]")


def shown(text: Any, limit: int = SHOWN_CHARS) -> str:
    """Text for a one-line message: control characters escaped, the middle of a long text cut out."""
    s = _CONTROL.sub(lambda m: m.group().encode("unicode_escape").decode("ascii"), str(text))
    if len(s) > limit:
        keep = max(limit - 5, 2)
        s = f"{s[:keep - keep // 3]}[...]{s[len(s) - keep // 3:]}"
    return s


class MissionError(ValueError):
    """One line for a person: file:line: field: what is wrong (what is allowed). `stage` says which check refused
    it where `where` does not: "read" (the file), "syntax" (YAML/JSON), "targets" (check_targets)."""

    def __init__(self, path: str, line: int | None, where: str, what: str, stage: str = ""):
        self.path, self.line, self.where, self.what, self.stage = path, line, where, what, stage
        p = shown(path, PATH_CHARS)
        loc = f"{p}:{line}" if line else p
        w, t = shown(where, 2 * SHOWN_CHARS), shown(what, 400)
        super().__init__(f"{loc}: {w}: {t}" if where else f"{loc}: {t}")


def read_text(path: str, limit: int, what: str) -> str:
    """The whole of a regular UTF-8 file of at most `limit` bytes, else MissionError (one line)."""
    def refused(why: str, line: int | None = None) -> MissionError:
        return MissionError(path.replace("\0", "\\0"), line, "", why, "read")

    if "\0" in path:  # no file can have that name (os.open would raise ValueError)
        raise refused(f"a {what} file name cannot hold a NUL byte")
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))  # a pipe must not block the open
    except FileNotFoundError:
        raise refused(f"no such {what} file") from None
    except OSError as exc:
        raise refused(f"cannot read it: {exc.strerror or exc}") from None
    try:
        st = os.fstat(fd)
        if stat.S_ISDIR(st.st_mode):
            raise refused(f"is a directory, not a {what} file")
        if not stat.S_ISREG(st.st_mode):
            raise refused(f"is not a regular file (a device, pipe or socket), not a {what} file")
        if st.st_size > limit:
            raise refused(f"too large: {st.st_size} bytes (a {what} file has at most {limit})")
        with os.fdopen(fd, "rb", closefd=False) as fh:
            data = fh.read(limit + 1)
    except OSError as exc:
        raise refused(f"cannot read it: {exc.strerror or exc}") from None
    finally:
        os.close(fd)
    if len(data) > limit:
        raise refused(f"too large: more than {limit} bytes (a {what} file has at most {limit})")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise refused(f"not UTF-8 text (byte {exc.start})", data[:exc.start].count(b"\n") + 1) from None


class _BoundedLoader(yaml.SafeLoader):
    """The safe loader with its recursive composer bounded (depth, aliases), and JSON's numbers (1e5) read as
    numbers, which YAML 1.1 would read as text."""

    def __init__(self, stream):
        super().__init__(stream)
        self._depth = 0
        self._aliases = 0

    def compose_node(self, parent, index):
        if self.check_event(yaml.AliasEvent):
            self._aliases += 1
            if self._aliases > MAX_ALIASES:
                raise _Refused(self.peek_event().start_mark, f"more than {MAX_ALIASES} aliases")
            return super().compose_node(parent, index)
        self._depth += 1
        try:
            if self._depth > MAX_NESTING:
                raise _Refused(self.peek_event().start_mark, f"nested deeper than {MAX_NESTING} levels")
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1


_JSON_FLOAT = re.compile(r"^[-+]?(?:0|[1-9][0-9]*)(?:\.[0-9]*)?[eE][-+]?[0-9]+$")
_BoundedLoader.add_implicit_resolver("tag:yaml.org,2002:float", _JSON_FLOAT, list("-+0123456789"))
if yaml.__with_libyaml__:
    class _CLoader(yaml.CSafeLoader):
        """libyaml's parser and composer (20x faster), used only once the nesting and the aliases are bounded."""

    _CLoader.add_implicit_resolver("tag:yaml.org,2002:float", _JSON_FLOAT, list("-+0123456789"))


class _Refused(Exception):
    def __init__(self, mark, what: str):
        self.mark, self.what = mark, what


def compose(path: str, text: str):
    """The node tree of `text` (None for an empty file), or MissionError at the line where it goes wrong. With
    libyaml: its event stream is counted first (nesting, aliases: libyaml's composer recurses), then it composes."""
    loader = None
    try:
        if yaml.__with_libyaml__:
            _bounded(yaml.parse(text, Loader=_CLoader))
            return yaml.compose(text, Loader=_CLoader)
        loader = _BoundedLoader(text)  # its reader refuses control characters at once
        return loader.get_single_node()
    except _Refused as exc:
        raise MissionError(path, exc.mark.line + 1 if exc.mark else None, "", exc.what, "syntax") from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        if mark is None and getattr(exc, "position", None) is not None:  # a ReaderError: bad characters
            line = text[:exc.position].count("\n") + 1
        else:
            line = mark.line + 1 if mark else None
        raise MissionError(path, line, "", f"YAML syntax error: {problem}", "syntax") from None
    finally:
        if loader is not None:
            loader.dispose()


def _bounded(events) -> None:
    """Refuse an event stream nested deeper than MAX_NESTING or with more than MAX_ALIASES aliases, stopping at
    the first event too many (a hostile file costs no more than that)."""
    depth = aliases = 0
    for ev in events:
        if isinstance(ev, yaml.CollectionStartEvent):
            depth += 1
            if depth > MAX_NESTING:
                raise _Refused(ev.start_mark, f"nested deeper than {MAX_NESTING} levels")
        elif isinstance(ev, yaml.CollectionEndEvent):
            depth -= 1
        elif isinstance(ev, yaml.AliasEvent):
            aliases += 1
            if aliases > MAX_ALIASES:
                raise _Refused(ev.start_mark, f"more than {MAX_ALIASES} aliases")


def compose_json(path: str, text: str, data: Any):
    """The node tree of JSON `text` that json.loads already read as `data`: its nesting checked on `data`, then
    composed by libyaml where it can (YAML and JSON differ at the edges: then the bounded composer)."""
    stack = [(data, 1)]
    while stack:
        obj, depth = stack.pop()
        if isinstance(obj, dict | list):
            if depth > MAX_NESTING:
                raise MissionError(path, None, "", f"nested deeper than {MAX_NESTING} levels", "syntax")
            stack.extend((v, depth + 1) for v in (obj.values() if isinstance(obj, dict) else obj))
    if yaml.__with_libyaml__:
        try:
            return yaml.compose(text, Loader=_CLoader)
        except yaml.YAMLError:
            pass  # e.g. a surrogate pair escape libyaml refuses: the Python composer reads it
    try:
        return compose(path, text)
    except MissionError as exc:
        raise MissionError(path, exc.line, "", f"valid JSON, but not readable with line numbers ({exc.what})",
                           "syntax") from None


PLAIN_TAGS = {f"tag:yaml.org,2002:{t}" for t in ("str", "int", "float", "bool", "null")}
_KIND_WORDS = {NUM: "a number", INT: "an integer", STR: "text", BOOL: "true or false"}


def node_kind(node) -> str:
    return "a mapping" if isinstance(node, yaml.MappingNode) else "a list" if isinstance(node, yaml.SequenceNode) \
        else f"{node.value!r}"


class Checker:
    """Typed reads of composed YAML nodes; each failure raises MissionError at the node's line."""

    def __init__(self, path: str):
        self.path = path
        self._constructor = yaml.constructor.SafeConstructor()  # its own: a constructor caches every node

    def fail(self, node, where: str, what: str):
        line = node.start_mark.line + 1 if node is not None else None
        raise MissionError(self.path, line, where, what)

    def key(self, knode, where: str) -> str:
        if not isinstance(knode, yaml.ScalarNode):
            self.fail(knode, where or "(top level)", f"a key must be plain text, got {node_kind(knode)[:20]}")
        return knode.value

    def mapping(self, node, where: str, keys: dict[str, Any], others: bool = False) -> dict[str, tuple[Any, Any]]:
        """The mapping's values read as `keys` says (key -> kind); an unknown key is an error unless `others`
        (then it is skipped unread)."""
        if not isinstance(node, yaml.MappingNode):
            self.fail(node, where, f"expected a mapping of {', '.join(sorted(keys))}, got {shown(node_kind(node))}")
        out = {}
        for knode, vnode in node.value:
            key = self.key(knode, where)
            at = f"{where}.{key}" if where else key
            if key not in keys:
                if others:
                    continue
                near = difflib.get_close_matches(key, list(keys), n=1) if len(key) <= 64 else []
                hint = f" (did you mean '{near[0]}'?)" if near else f" (allowed: {', '.join(sorted(keys))})"
                self.fail(knode, at, f"unknown key '{shown(key)}'{hint}")
            if key in out:
                self.fail(knode, at, "given twice")
            out[key] = (self.value(vnode, at, keys[key]), vnode)
        return out

    def value(self, node, where: str, kind: Any, nullable: bool = False):
        """A scalar of `kind` (NUM, INT, STR, BOOL), or the node itself for kind dict / list. `nullable`: null
        reads as None."""
        if kind is dict:
            if not isinstance(node, yaml.MappingNode):
                self.fail(node, where, f"expected a mapping, got {shown(node_kind(node))}")
            return node
        if kind is list:
            if not isinstance(node, yaml.SequenceNode):
                self.fail(node, where, f"expected a list, got {shown(node_kind(node))}")
            return node
        if not isinstance(node, yaml.ScalarNode):
            self.fail(node, where, f"expected {_KIND_WORDS.get(kind, kind)}, got {node_kind(node)}")
        if node.tag not in PLAIN_TAGS:  # !!timestamp, !!binary, !!python/...: nothing a mission needs
            tag = node.tag.replace("tag:yaml.org,2002:", "!!")
            self.fail(node, where, f"the tag {shown(tag)} is not allowed (plain text, numbers, true/false)")
        try:
            v = self._constructor.construct_object(node)
        except (yaml.YAMLError, ValueError, OverflowError) as exc:  # !!float abc, an integer of 5000 digits
            self.fail(node, where, f"not a plain value ({shown(str(exc).splitlines()[0] if str(exc) else exc)})")
        if v is None and nullable:
            return None
        if kind == STR:
            if not isinstance(v, str):
                self.fail(node, where, f"expected text, got {shown(repr(node.value))}")
            return v
        if kind == BOOL:
            if not isinstance(v, bool):
                self.fail(node, where, f"expected true or false, got {shown(repr(node.value))}")
            return v
        if isinstance(v, bool) or not isinstance(v, int | float) or (kind == INT and not isinstance(v, int)):
            self.fail(node, where, f"expected {_KIND_WORDS.get(kind, kind)}, got {shown(repr(node.value))}")
        if isinstance(v, float) and not math.isfinite(v):
            self.fail(node, where, f"expected a finite number, got {shown(repr(node.value))}")
        if kind == INT and abs(v) > INT32_MAX:
            self.fail(node, where, f"{shown(node.value)} is out of range (an integer is within +-{INT32_MAX})")
        if abs(v) > FLOAT32_MAX:
            self.fail(node, where, f"{shown(node.value)} is out of range (at most {FLOAT32_MAX:.3g} in magnitude, "
                      "MAVLink's float)")
        return float(v) if kind == NUM else int(v)

    def numbers(self, node, where: str, n: int | None = None) -> list[float]:
        if not isinstance(node, yaml.SequenceNode) or (n is not None and len(node.value) != n):
            self.fail(node, where, f"expected a list of {n} numbers" if n else "expected a list of numbers")
        return [self.value(x, f"{where}[{i}]", NUM) for i, x in enumerate(node.value)]
