"""Settings declared once: a frozen dataclass whose field annotations carry their constraints.

A settings class (``UpdateSettings``, ``ImpactTest``, the study file's
``EvidenceSpec``) declares each setting once, as a dataclass field whose type
is ``Annotated[type, pydantic.Field(ge=..., le=...)]`` with its default. From
that one declaration follow

- the library's validation (the class's ``__post_init__`` calls
  :func:`check_settings`),
- the study file's validation of the same section (:func:`validate_settings`:
  the keys allowed, their types, bounds and defaults, with the study file's
  messages: key path, line, what was expected and what was received),
- the documentation table of the API reference (:func:`settings_table`;
  descriptions from the class's numpydoc Parameters section).

Validation is pydantic's (strict: a TOML ``true`` is not an integer, ``"4"``
is not a number, and non-finite numbers are refused); this module only turns
its errors into the project's messages. Relations between settings (burn-in
below the iterations, a cut-off after the pulse) stay in the classes.
"""

from __future__ import annotations

import dataclasses
import difflib
import functools
import math
import types
import typing
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np
import pydantic

from .errors import HsiloopError, shown

__all__ = ["check_settings", "settings_model", "settings_table", "validate_settings"]


@functools.cache
def settings_model(settings_class: type) -> type[pydantic.BaseModel]:
    """The pydantic model of a settings dataclass: its fields' annotated types and defaults.

    Parameters
    ----------
    settings_class : type
        A dataclass whose fields are annotated (``Annotated[int, Field(ge=1)]``).

    Returns
    -------
    type of pydantic.BaseModel
        Strict, with unknown keys forbidden and non-finite numbers refused.
    """
    hints = typing.get_type_hints(settings_class, include_extras=True)
    fields: dict[str, Any] = {
        f.name: (hints[f.name], _default(f)) for f in dataclasses.fields(settings_class) if f.init
    }
    config = pydantic.ConfigDict(strict=True, extra="forbid", allow_inf_nan=False, frozen=True)
    return pydantic.create_model(f"{settings_class.__name__}Settings", __config__=config, **fields)


def _default(f: dataclasses.Field) -> Any:
    if f.default is not dataclasses.MISSING:
        return f.default
    if f.default_factory is not dataclasses.MISSING:
        return pydantic.Field(default_factory=f.default_factory)
    return ...


def _plain(value: Any) -> Any:
    """Numpy scalars as Python numbers, lists as tuples, in tables too.

    Strict validation refuses ``np.int64`` as an int and a list as a tuple;
    settings hold no lists.
    """
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, list | tuple):
        return tuple(_plain(v) for v in value)
    if isinstance(value, Mapping):
        return {k: _plain(v) for k, v in value.items()}
    return value


def _message(error: Mapping[str, Any], choices: Callable[[str], tuple[str, ...]]) -> str:
    """One pydantic error as the project words it: what was expected, what was received."""
    kind, value, ctx = error["type"], error.get("input"), error.get("ctx") or {}
    received = shown(value)
    if kind in ("int_type", "int_parsing", "int_from_float"):
        return f"expected an integer, received {received}"
    if kind in ("float_type", "float_parsing", "finite_number"):
        return f"expected a finite number, received {received}"
    if kind in ("bool_type", "bool_parsing"):
        return f"expected true or false, received {received}"
    if kind in ("string_type", "str_type"):
        return f"expected a string, received {received}"
    if kind in ("tuple_type", "list_type"):
        return f"expected a list, received {received}"
    if kind == "greater_than_equal":
        return f"expected {_kind(ctx['ge'])} >= {_number(ctx['ge'])}, received {value}"
    if kind == "greater_than":
        return f"expected {_kind(ctx['gt'])} > {_number(ctx['gt'])}, received {value}"
    if kind == "less_than_equal":
        return f"at most {_number(ctx['le'])}, received {_number(value)}"
    if kind == "less_than":
        return f"below {_number(ctx['lt'])}, received {_number(value)}"
    if kind == "literal_error":
        options = choices(str(error["loc"][0]))
        close = difflib.get_close_matches(str(value), list(options), n=1, cutoff=0.5) if options else []
        hint = f" (did you mean '{close[0]}'?)" if close else ""
        return f"expected one of {', '.join(map(repr, options))}, received {received}{hint}"
    if kind == "too_short":
        return f"expected at least {ctx.get('min_length', 1)} item(s), received {received}"
    if kind == "too_long":
        return f"expected at most {ctx.get('max_length')} item(s), received {received}"
    if kind == "string_too_short":
        return f"expected at least {ctx.get('min_length', 1)} character(s), received {received}"
    if kind == "string_too_long":
        return f"expected at most {ctx.get('max_length')} character(s), received {received}"
    if kind == "missing":
        return "is required"
    return f"{error['msg']}, received {received}"


def _kind(bound: Any) -> str:
    """An integer field's bounds are integers (pydantic keeps the declared type)."""
    return "an integer" if isinstance(bound, int) and not isinstance(bound, bool) else "a number"


def _number(value: Any) -> str:
    if isinstance(value, int) and not isinstance(value, bool):
        return f"{value:,}"
    return f"{value:g}" if isinstance(value, float) and math.isfinite(value) else repr(value)


def _choices(cls: type) -> Callable[[str], tuple[str, ...]]:
    hints = typing.get_type_hints(cls, include_extras=True)

    def literal(hint: Any) -> tuple[str, ...]:
        if typing.get_origin(hint) is typing.Literal:
            return tuple(str(a) for a in typing.get_args(hint))
        for arg in typing.get_args(hint):  # inside Annotated, tuple[...], X | None
            found = literal(arg)
            if found:
                return found
        return ()

    def of(name: str) -> tuple[str, ...]:
        return literal(hints.get(name))

    return of


def validate_settings(
    settings_class: type, values: Mapping[str, Any], *, error: Callable[[tuple[str | int, ...], str], Exception]
) -> dict:
    """The given settings of ``settings_class``, validated against its declaration; defaults are not filled in.

    Each value is checked against its field's type and bounds, then the relations between them against the
    class's ``relation_error(values)`` classmethod, if it has one (it returns the setting to change, a key path
    with dots, and what is wrong, or None; settings not given are at their defaults).

    Parameters
    ----------
    settings_class : type
        The settings dataclass.
    values : mapping
        Some of its settings by name (e.g. a study file's table).
    error : callable
        ``error(path, message)`` returns the exception to raise for the first bad setting, ``path``
        its key path below ``values`` (a name, then list indices): the study file's error names
        it with its line.

    Returns
    -------
    dict
        The settings given, as validated (tuples for lists).
    """
    model = settings_model(settings_class)
    given = {k: _plain(v) for k, v in values.items()}
    try:
        checked = model.model_validate(given)
    except pydantic.ValidationError as exc:
        errors = exc.errors()
        path = _key_path(given, errors[0]["loc"])
        # A union (an integer or "all") fails once per member: one message naming every alternative.
        alternatives = [_message(e, _choices(settings_class)) for e in errors if _key_path(given, e["loc"]) == path]
        if len(alternatives) > 1 and all(", received " in a for a in alternatives):
            received = alternatives[0].rsplit(", received ", 1)[1]
            wanted = [a.rsplit(", received ", 1)[0].removeprefix("expected ") for a in alternatives]
            message = f"expected {' or '.join(dict.fromkeys(wanted))}, received {received}"
        else:
            message = alternatives[0]
        raise error(path, message) from None
    out = {k: getattr(checked, k) for k in values}
    # Relations between settings (a burn-in below the iterations, a band's low end below its high end): the
    # class's own ``relation_error``, named by the setting (a key path with dots) a user would change.
    relation = getattr(settings_class, "relation_error", None)
    problem = relation(out) if relation is not None else None
    if problem is not None:
        raise error(tuple(problem[0].split(".")), problem[1])
    return out


def _key_path(given: Mapping[str, Any], loc: tuple) -> tuple[str | int, ...]:
    """The part of a pydantic error's location that is a key path of the input (union members' tags dropped)."""
    path: list[str | int] = []
    node: Any = given
    for part in loc:
        key = isinstance(node, Mapping) and part in node
        index = isinstance(node, tuple | list) and isinstance(part, int) and 0 <= part < len(node)
        if key or index:
            node = node[part]
            path.append(part)
    return tuple(path)


def check_settings(settings: Any) -> None:
    """Validate a settings dataclass' values against its declaration (from its ``__post_init__``).

    Parameters
    ----------
    settings : object
        An instance of a settings dataclass.

    Raises
    ------
    HsiloopError
        ``"<Class>: <field> <what was expected>, received <value>"`` for the first bad field.
    """
    cls = type(settings)
    values = {f.name: getattr(settings, f.name) for f in dataclasses.fields(cls) if f.init}

    def error(path: tuple[str | int, ...], message: str) -> Exception:
        name = "".join(f"[{p}]" if isinstance(p, int) else f".{p}" for p in path).lstrip(".")
        return HsiloopError(f"{cls.__name__}: {name}: {message}")

    validate_settings(cls, values, error=error)


def settings_table(settings_class: type, names: tuple[str, ...] | None = None) -> list[tuple[str, str, str, str]]:
    """Each setting's name, type, default and constraint, as the documentation table lists them.

    Parameters
    ----------
    settings_class : type
        The settings dataclass.
    names : tuple of str, optional
        Only these settings, in this order (default: all).

    Returns
    -------
    list of (str, str, str, str)
    """
    model = settings_model(settings_class)
    rows = []
    for name in names or tuple(model.model_fields):
        info = model.model_fields[name]
        default = "required" if info.is_required() else repr(info.get_default(call_default_factory=True))
        rows.append((name, _type_name(info.annotation), default, _bounds(info.metadata)))
    return rows


def _bounds(metadata: Any) -> str:
    """A field's constraints in words: ``> 0``, ``>= 1, <= 100``, ``1 to 200 items``."""
    # An inner Annotated keeps its pydantic.Field whole; the field's own metadata is already split up.
    items = [m for item in metadata for m in (item.metadata if isinstance(item, pydantic.fields.FieldInfo) else [item])]
    limits = []
    for item in items:
        for attr, sign in (("gt", ">"), ("ge", ">="), ("lt", "<"), ("le", "<=")):
            bound = getattr(item, attr, None)
            if bound is not None:
                limits.append(f"{sign} {_number(bound)}")
    low = next((m.min_length for m in items if getattr(m, "min_length", None) is not None), None)
    high = next((m.max_length for m in items if getattr(m, "max_length", None) is not None), None)
    if low is not None and high is not None:
        limits.append(f"{low} item(s)" if low == high else f"{low} to {high} items")
    elif low is not None:
        limits.append(f"at least {low} item(s)")
    elif high is not None:
        limits.append(f"at most {high} items")
    return ", ".join(limits)


def _type_name(hint: Any) -> str:
    if typing.get_origin(hint) is typing.Annotated:  # an item's own constraints, e.g. tuple of float (> 0)
        base, *metadata = typing.get_args(hint)
        bounds = _bounds(metadata)
        return f"{_type_name(base)} ({bounds})" if bounds else _type_name(base)
    if typing.get_origin(hint) in (dict, Mapping):
        return f"table of {_type_name(typing.get_args(hint)[1])}"
    if typing.get_origin(hint) is typing.Literal:
        return " | ".join(repr(a) for a in typing.get_args(hint))
    args = typing.get_args(hint)
    if args and type(None) in args:
        return " | ".join(_type_name(a) for a in args if a is not type(None)) + " | None"
    if typing.get_origin(hint) in (typing.Union, types.UnionType):
        return " | ".join(_type_name(a) for a in args)
    if typing.get_origin(hint) is tuple:
        return f"tuple of {_type_name(args[0])}" if args else "tuple"
    return getattr(hint, "__name__", str(hint))
