"""Typed, frozen dataclasses from plain YAML data, with errors that name file and key path.

Klipper-style bounded getters, done declaratively: a field's ``metadata`` may carry ``min``,
``max`` (inclusive), ``gt`` / ``lt`` (exclusive) and, for float tuples, ``increasing`` (strictly)
or ``length``. A dataclass may define ``_check(self)`` for cross-field rules; it raises
:class:`CheckError` naming the offending key relative to the dataclass.

Supported field types: float, int, bool, str, Literal[...], nested dataclasses, tuple[X, ...],
dict[str, X], ``X | None`` (only with a default) and ``X | Y`` (the first alternative the value
converts to, e.g. a list of numbers or a list of rows).
"""

from __future__ import annotations

import dataclasses
import math
import types
import typing
from collections.abc import Callable
from typing import Any, Literal, NoReturn, TypeVar, dataclass_transform, get_args, get_origin, get_type_hints

from awp_console.errors import ConfigError


class CheckError(ValueError):
    """Raised by a dataclass ``_check``: ``key`` is relative to that dataclass ('' for itself)."""

    def __init__(self, key: str, message: str):
        self.key = key
        self.message = message
        super().__init__(message)


def bounded(
    *,
    min: float | None = None,
    max: float | None = None,
    gt: float | None = None,
    lt: float | None = None,
    increasing: bool = False,
    length: int | None = None,
    default: Any = dataclasses.MISSING,
    unit: str | None = None,
) -> Any:
    """A dataclass field with bounds checked at load time."""
    meta: dict[str, Any] = {
        k: v for k, v in dict(min=min, max=max, gt=gt, lt=lt, length=length, unit=unit).items() if v is not None
    }
    if increasing:
        meta["increasing"] = True
    if default is dataclasses.MISSING:
        return dataclasses.field(metadata=meta)
    if isinstance(default, (list, dict)):
        return dataclasses.field(default_factory=lambda: default, metadata=meta)
    return dataclasses.field(default=default, metadata=meta)


_T = TypeVar("_T")


@dataclass_transform(field_specifiers=(bounded, dataclasses.field))
def dataclass(*, frozen: bool = False) -> Callable[[type[_T]], type[_T]]:
    """``dataclasses.dataclass`` that type checkers know takes :func:`bounded` fields (with or
    without ``default=``) like ``dataclasses.field``."""
    return dataclasses.dataclass(frozen=frozen)


def _join(path: str, key: str | int) -> str:
    if isinstance(key, int):
        return f"{path}[{key}]"
    return f"{path}.{key}" if path else key


def _type_name(tp: Any) -> str:
    origin = get_origin(tp)
    if origin is Literal:
        return "one of " + ", ".join(repr(a) for a in get_args(tp))
    if dataclasses.is_dataclass(tp):
        return "a mapping"
    if origin is tuple:
        return "a list"
    if origin is dict:
        return "a mapping"
    return {float: "a number", int: "an integer", bool: "true or false", str: "a string"}.get(tp, str(tp))


def _long_name(tp: Any) -> str:
    """Like :func:`_type_name`, with the item type of lists ("a list of numbers")."""
    return "a list of " + _plural(get_args(tp)[0]) if get_origin(tp) is tuple else _type_name(tp)


def _plural(tp: Any) -> str:
    if get_origin(tp) is tuple:
        return "lists of " + _plural(get_args(tp)[0])
    name = _type_name(tp)
    return name[name.index(" ") + 1 :] + "s" if name.startswith(("a ", "an ")) else name


def _check_bounds(value: Any, meta: typing.Mapping[str, Any], fail: Callable[[str], NoReturn]) -> None:
    unit = f" {meta['unit']}" if "unit" in meta else ""
    values = value if isinstance(value, tuple) else (value,)
    for i, v in enumerate(values):
        if not isinstance(v, (int, float)) or isinstance(v, bool):
            continue
        where = f" (item {i})" if isinstance(value, tuple) else ""
        if "min" in meta and v < meta["min"]:
            fail(f"value {v}{where} out of range: expected >= {meta['min']:g}{unit}")
        if "max" in meta and v > meta["max"]:
            fail(f"value {v}{where} out of range: expected <= {meta['max']:g}{unit}")
        if "gt" in meta and not v > meta["gt"]:
            fail(f"value {v}{where} out of range: expected > {meta['gt']:g}{unit}")
        if "lt" in meta and not v < meta["lt"]:
            fail(f"value {v}{where} out of range: expected < {meta['lt']:g}{unit}")
    if meta.get("length") is not None and len(values) != meta["length"]:
        fail(f"expected {meta['length']} items, got {len(values)}")
    if meta.get("increasing"):
        for i in range(1, len(values)):
            if not values[i] > values[i - 1]:
                fail(
                    f"table is not monotonic: item {i} ({values[i]}) must be greater than "
                    f"item {i - 1} ({values[i - 1]})"
                )


def _convert(tp: Any, raw: Any, file: str, path: str) -> Any:
    def fail(msg: str) -> typing.NoReturn:
        raise ConfigError(file, path, msg)

    origin = get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        args = [a for a in get_args(tp) if a is not type(None)]
        if raw is None:
            return None
        if len(args) == 1:
            return _convert(args[0], raw, file, path)
        for alt in args:  # X | Y: the first alternative the value converts to
            try:
                return _convert(alt, raw, file, path)
            except ConfigError:
                pass
        shown = repr(raw) if len(repr(raw)) <= 60 else repr(raw)[:57] + "..."
        fail(f"wrong value {shown}: expected " + " or ".join(_long_name(a) for a in args))
    if isinstance(tp, type) and dataclasses.is_dataclass(tp):
        return build(tp, raw, file=file, path=path)
    if origin is Literal:
        if raw not in get_args(tp):
            fail(f"wrong value {raw!r}: expected {_type_name(tp)}")
        return raw
    if origin is tuple:
        if not isinstance(raw, list):
            fail(f"wrong type {type(raw).__name__}: expected a list")
        (item_tp, _ellipsis) = get_args(tp)
        return tuple(_convert(item_tp, v, file, _join(path, i)) for i, v in enumerate(raw))
    if origin is dict:
        if not isinstance(raw, dict):
            fail(f"wrong type {type(raw).__name__}: expected a mapping")
        _k, item_tp = get_args(tp)
        return {str(k): _convert(item_tp, v, file, _join(path, str(k))) for k, v in raw.items()}
    if tp is float:
        if isinstance(raw, bool) or not isinstance(raw, (int, float)):
            fail(f"wrong type {type(raw).__name__} ({raw!r}): expected a number")
        if not math.isfinite(raw):
            fail(f"value {raw} is not finite")
        return float(raw)
    if tp is int:
        if isinstance(raw, bool) or not isinstance(raw, int):
            fail(f"wrong type {type(raw).__name__} ({raw!r}): expected an integer")
        return raw
    if tp is bool:
        if not isinstance(raw, bool):
            fail(f"wrong type {type(raw).__name__} ({raw!r}): expected true or false")
        return raw
    if tp is str:
        if not isinstance(raw, str):
            fail(f"wrong type {type(raw).__name__} ({raw!r}): expected a string")
        return raw
    raise TypeError(f"schema: unsupported field type {tp!r} at {path}")


def build(cls: type[_T], raw: Any, *, file: str, path: str = "") -> _T:
    """Build dataclass ``cls`` from ``raw`` (a mapping from YAML), validating every key."""
    if not isinstance(raw, dict):
        raise ConfigError(file, path, f"wrong type {type(raw).__name__}: expected a mapping")
    hints = get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}  # type: ignore[arg-type]  # cls is a dataclass by contract
    unknown = [k for k in raw if k not in fields]
    if unknown:
        raise ConfigError(file, _join(path, str(unknown[0])), f"unknown key; expected one of: {', '.join(fields)}")
    kwargs: dict[str, Any] = {}
    for name, f in fields.items():
        key_path = _join(path, name)
        if name not in raw:
            if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
                raise ConfigError(file, key_path, f"missing key: expected {_type_name(hints[name])}")
            continue
        value = _convert(hints[name], raw[name], file, key_path)

        def fail(msg: str, key_path: str = key_path) -> typing.NoReturn:
            raise ConfigError(file, key_path, msg)

        if value is not None:
            _check_bounds(value, f.metadata, fail)
        kwargs[name] = value
    obj = cls(**kwargs)
    check = getattr(obj, "_check", None)
    if check is not None:
        try:
            check()
        except CheckError as e:
            raise ConfigError(file, _join(path, e.key) if e.key else path, e.message) from None
    return obj
