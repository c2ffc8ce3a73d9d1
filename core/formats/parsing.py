"""Parsing what a user gives, within bounds: JSON and YAML nested at most MAX_NESTING levels deep, YAML aliases
that expand to at most MAX_YAML_NODES nodes, and every failure one InputError line naming the file.

Python's JSON and YAML parsers recurse once per level, so a 100,000-deep document ends in a RecursionError
(an internal error, not a line saying what is wrong), and a YAML "billion laughs" of a few hundred bytes
expands to 10⁹ nodes for whatever walks it. No file graspstudio reads nests deeper than a handful of levels.
"""

from __future__ import annotations

import json
import re
import typing
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from graspstudio.core.errors import InputError

MAX_NESTING = 64
"""The deepest nesting of lists and tables a JSON or YAML file may have (graspstudio's own go 5 deep)."""
TOO_MANY_DIGITS = "a number of more digits than Python reads (4300)"
"""The problem of an integer longer than Python's int/str conversion takes (`sys.get_int_max_str_digits`)."""
MAX_YAML_NODES = 1_000_000
"""The most nodes a YAML document may expand to, every alias counted as the nodes it stands for."""

_JSON_STRING = re.compile(rb'"[^"\\]*(?:\\.[^"\\]*)*"', re.DOTALL)
_NOT_STRUCTURE = bytes(c for c in range(256) if c not in b'[]{}"\\')
"""Every byte but brackets, quotes and backslashes: what the nesting of a JSON text does not depend on."""


def json_nesting(text: str | bytes) -> int:
    """How deep the lists and objects of a well-formed JSON text nest (0 for a bare value), at C speed."""
    data = text.encode("utf-8", "surrogatepass") if isinstance(text, str) else text
    skeleton = data.translate(None, _NOT_STRUCTURE)
    if b"\\" not in skeleton:
        # Without escapes, quotes alternate open/close: dropping adjacent pairs keeps every bracket on its side
        # of the strings (two strings merged into one), and leaves few strings for the pattern below.
        skeleton = skeleton.replace(b'""', b"")
    if b'"' in skeleton:
        skeleton = _JSON_STRING.sub(b"", skeleton)
    if not skeleton:
        return 0
    brackets = np.frombuffer(skeleton, dtype=np.uint8)
    steps = np.where((brackets == ord("[")) | (brackets == ord("{")), 1, -1)
    return int(np.cumsum(steps).max())


def too_deep(what: str) -> str:
    """The problem of a document nested deeper than MAX_NESTING."""
    return f"not valid {what}: nested more than {MAX_NESTING} levels deep"


def parse_json(text: str, path: str | Path | None) -> Any:
    """Parsed JSON, or one InputError naming `path` (a syntax error's line and column, or too deep a nesting)."""
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise InputError(f"not valid JSON: {exc.msg} at line {exc.lineno} column {exc.colno}", path=path) from None
    except ValueError:  # json reads integers of any length but Python converts at most 4300 digits
        raise InputError(f"not valid JSON: {TOO_MANY_DIGITS}", path=path) from None
    except RecursionError:
        raise InputError(too_deep("JSON"), path=path) from None
    # The parser recursed once per level without complaint below Python's recursion limit: whatever walks
    # the data next (a message's repr, a check) must not be the first to hit it.
    if isinstance(data, (list, dict)) and json_nesting(text) > MAX_NESTING:
        raise InputError(too_deep("JSON"), path=path)
    return data


class _BoundedLoader(yaml.SafeLoader):
    """yaml.SafeLoader that refuses documents nested deeper than MAX_NESTING, an alias inside the node it
    names (a document that contains itself), and aliases that expand beyond MAX_YAML_NODES nodes."""

    def __init__(self, stream: str) -> None:
        super().__init__(stream)
        self._parents: list[Any] = []
        """The `parent` of every compose_node call under way: the collections still being composed."""
        self._nodes = 0
        self._sizes: dict[int, int] = {}
        """Nodes each composed node expands to (so an alias counts as what it stands for)."""

    def _refuse(self, problem: str) -> typing.NoReturn:
        raise yaml.MarkedYAMLError(problem=problem, problem_mark=self.peek_event().start_mark)

    def compose_node(self, parent: Any, index: Any) -> Any:
        if self.check_event(yaml.AliasEvent):
            anchor = self.peek_event().anchor
            named = self.anchors.get(anchor)
            if named is not None and any(named is node for node in (*self._parents, parent)):
                self._refuse(f"alias *{anchor} is inside the node it names")
            node = super().compose_node(parent, index)
            self._count(self._sizes.get(id(node), 1))
            return node
        if len(self._parents) >= MAX_NESTING:
            self._refuse(f"nested more than {MAX_NESTING} levels deep")
        before = self._nodes
        self._count(1)
        self._parents.append(parent)
        try:
            node = super().compose_node(parent, index)
        finally:
            self._parents.pop()
        self._sizes[id(node)] = self._nodes - before
        return node

    def _count(self, nodes: int) -> None:
        self._nodes += nodes
        if self._nodes > MAX_YAML_NODES:
            self._refuse(f"its aliases expand to more than {MAX_YAML_NODES:,} nodes")


def parse_yaml(text: str, path: str | Path | None) -> Any:
    """Parsed YAML (safe tags only), or one InputError naming `path` with the line and column of the problem."""
    loader = _BoundedLoader(text)
    try:
        return loader.get_single_data()
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        problem = getattr(exc, "problem", None) or type(exc).__name__
        where = f" at line {mark.line + 1} column {mark.column + 1}" if mark is not None else ""
        raise InputError(f"not valid YAML: {' '.join(str(problem).split())}{where}", path=path) from None
    except ValueError:  # an integer of more digits than Python converts
        raise InputError(f"not valid YAML: {TOO_MANY_DIGITS}", path=path) from None
    except RecursionError:
        raise InputError(too_deep("YAML"), path=path) from None
    finally:
        loader.dispose()
