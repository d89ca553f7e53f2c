"""YAML for config files: safe, bounded, strict about keys, parsed by libyaml where present.

Rules (both loaders): ``1e8`` is a float (YAML 1.1 needs ``1.55e+8``); a duplicate key is
refused with both lines; nesting depth, alias count and the expanded size are bounded, so a
"billion laughs" stops at the limit without building or printing its expansion.

:func:`load_yaml` parses with libyaml's C parser (PyYAML's ``CParser``: some 40 times faster than
the Python one; the shaper calibration file took 0.2-0.4 s, a cost every process paid on
start) and checks the composed node graph against the limits (aliases are shared nodes there:
the graph is as small as the text). Without libyaml it composes with the Python parser, which
checks the limits node by node as it goes. Both raise :class:`yaml.YAMLError` with a mark.
"""

from __future__ import annotations

import re
from typing import Any

import yaml

#: Limits on a machine file (the shipped ones are ~10 kB, nest 6 deep, use no aliases): a file
#: beyond them is refused before (or while) it is parsed, never expanded
MAX_FILE_BYTES = 1 << 20
MAX_DEPTH = 40
MAX_ALIASES = 100
MAX_NODES = 200_000  # after alias expansion

_FLOAT = re.compile(r"""^[-+]?(?:[0-9][0-9_]*)(?:\.[0-9_]*)?(?:[eE][-+]?[0-9]+)$""", re.X)


class Refused(yaml.YAMLError):
    """A file beyond one of the limits (or with a duplicate key), at ``problem_mark``."""

    def __init__(self, mark: Any, problem: str):
        super().__init__(problem)
        self.problem_mark = mark
        self.problem = problem


def _short(value: Any, n: int = 60) -> str:
    text = repr(value)
    return text if len(text) <= n else text[: n - 3] + "..."


def _too_deep(mark: Any) -> Refused:
    return Refused(mark, f"nested deeper than {MAX_DEPTH} levels")


def _too_many_aliases(mark: Any) -> Refused:
    return Refused(mark, f"more than {MAX_ALIASES} aliases (*name)")


def _too_big(mark: Any) -> Refused:
    return Refused(mark, f"expands to more than {MAX_NODES} values (aliases of aliases?)")


def _children(node: Any) -> list[Any]:
    if isinstance(node, yaml.SequenceNode):
        return list(node.value)
    if isinstance(node, yaml.MappingNode):
        return [n for pair in node.value for n in pair]
    return []


class _NoDuplicateKeys(yaml.constructor.SafeConstructor):
    def construct_mapping(self, node: Any, deep: bool = False) -> Any:
        if isinstance(node, yaml.MappingNode):
            seen: dict[Any, Any] = {}
            for key_node, _value in node.value:
                key = self.construct_object(key_node, deep=deep)
                try:
                    first = seen.get(key)
                except TypeError:
                    continue  # unhashable key: the base class reports it
                if first is not None:
                    raise Refused(key_node.start_mark, f"duplicate key {_short(key)} (first at line {first.line + 1})")
                seen[key] = key_node.start_mark
        return super().construct_mapping(node, deep=deep)


class PythonLoader(yaml.reader.Reader, yaml.scanner.Scanner, yaml.parser.Parser, yaml.composer.Composer,
                   _NoDuplicateKeys, yaml.resolver.Resolver):  # fmt: skip
    """The pure-Python loader: the limits checked node by node while composing."""

    def __init__(self, stream: str):
        yaml.reader.Reader.__init__(self, stream)
        yaml.scanner.Scanner.__init__(self)
        yaml.parser.Parser.__init__(self)
        yaml.composer.Composer.__init__(self)
        _NoDuplicateKeys.__init__(self)
        yaml.resolver.Resolver.__init__(self)
        self._depth = 0
        self._aliases = 0
        self._sizes: dict[int, int] = {}  # id(node) -> node count once aliases are expanded

    def compose_node(self, parent: Any, index: Any) -> Any:
        if self.check_event(yaml.AliasEvent):
            self._aliases += 1
            if self._aliases > MAX_ALIASES:
                raise _too_many_aliases(self.peek_event().start_mark)  # type: ignore[no-untyped-call]
            return super().compose_node(parent, index)
        self._depth += 1
        if self._depth > MAX_DEPTH:
            raise _too_deep(self.peek_event().start_mark)  # type: ignore[no-untyped-call]
        try:
            node = super().compose_node(parent, index)
        finally:
            self._depth -= 1
        if node is None:
            return node
        size = 1 + sum(self._sizes.get(id(c), 1) for c in _children(node))
        if size > MAX_NODES:
            raise _too_big(node.start_mark)
        self._sizes[id(node)] = size
        return node


def check_graph(root: Any) -> None:
    """The limits :class:`PythonLoader` checks while composing, on a composed node graph, in the
    same order (document order; depth and aliases on the way down, the expanded size on the way
    up): a node met again is an alias (an alias of a node still being composed, a cycle, counts
    one value, as there)."""
    sizes: dict[int, int] = {}
    entered: set[int] = set()
    aliases = 0
    stack: list[tuple[Any, int, bool]] = [(root, 1, False)]
    while stack:
        node, depth, leaving = stack.pop()
        if leaving:
            size = 1 + sum(sizes.get(id(c), 1) for c in _children(node))
            if size > MAX_NODES:
                raise _too_big(node.start_mark)
            sizes[id(node)] = size
            continue
        if id(node) in entered:
            aliases += 1
            if aliases > MAX_ALIASES:
                raise _too_many_aliases(node.start_mark)
            continue
        if depth > MAX_DEPTH:
            raise _too_deep(node.start_mark)
        entered.add(id(node))
        stack.append((node, depth, True))
        stack.extend((c, depth + 1, False) for c in reversed(_children(node)))


def _libyaml_loader() -> type | None:
    """libyaml's parser and composer, then :func:`check_graph`, then the strict constructor
    (None: PyYAML built without libyaml)."""
    try:
        from yaml._yaml import CParser
    except ImportError:
        return None

    class CLoader(CParser, _NoDuplicateKeys, yaml.resolver.Resolver):
        def __init__(self, stream: str):
            CParser.__init__(self, stream)
            _NoDuplicateKeys.__init__(self)
            yaml.resolver.Resolver.__init__(self)

        def get_single_data(self) -> Any:
            try:
                node = self.get_single_node()
            except yaml.MarkedYAMLError as e:
                if "maximum nesting depth" in str(e.problem):  # libyaml's own bound: 1000 levels
                    raise _too_deep(e.problem_mark) from None
                raise
            if node is None:
                return None
            check_graph(node)
            return self.construct_document(node)

    return CLoader


LOADERS: tuple[type, ...] = tuple(x for x in (_libyaml_loader(), PythonLoader) if x is not None)

for _loader in LOADERS:
    _loader.add_implicit_resolver("tag:yaml.org,2002:float", _FLOAT, list("-+0123456789"))  # type: ignore[attr-defined]


def load_yaml(text: str, loader: type | None = None) -> Any:
    """The document in ``text`` (libyaml's loader unless ``loader`` is given: one of
    :data:`LOADERS`). Raises :class:`yaml.YAMLError` (a :class:`Refused` beyond a limit)."""
    return yaml.load(text, Loader=loader or LOADERS[0])  # noqa: S506 - a safe loader


__all__ = ["LOADERS", "MAX_ALIASES", "MAX_DEPTH", "MAX_FILE_BYTES", "MAX_NODES", "Refused", "check_graph", "load_yaml"]
