"""`Settings`: the base of every settings model of the project, and its two rules.

Every option and config field (a teacher's or a learner's config, a run's `RunConfig`,
a grid, an executor, a benchmark's config) is a `Settings`, so the rules hold in this
one place for all of them, however a value arrives (``--teacher-option``,
``--learner-option``, ``--set``, a TOML spec, a config.json, Python):

* numbers are finite: ``inf``, ``-inf`` and ``nan`` are refused, also inside the free
  option tables (``teacher_options``, ``learner_options``) that hold values of any type.
  Strict JSON has no such numbers, so a refused value is one that would otherwise be
  written as ``null`` and read back as something else;
* a bool is not a number, and a number is not a bool: ``bootstrap=true`` is refused
  where an integer is expected, ``pretrain=1`` where true or false is.

A refused value raises pydantic's ValidationError at the field, the message naming the
option inside an option table (``teacher_options: high_return: inf is not a finite
number``): input refused before any work starts.
"""

from __future__ import annotations

import math
import numbers
import types
from collections.abc import Iterator
from typing import Annotated, Any, Literal, Union, get_args, get_origin

import numpy as np
from pydantic import BaseModel, ConfigDict, ValidationInfo, field_validator
from pydantic_core import PydanticCustomError


class Settings(BaseModel):
    """Base of every settings model: numbers finite, bools and numbers kept apart."""

    model_config = ConfigDict(allow_inf_nan=False)

    @field_validator("*", mode="before")
    @classmethod
    def _finite_and_typed(cls, value: Any, info: ValidationInfo) -> Any:
        field = cls.model_fields.get(info.field_name or "")
        annotation = field.annotation if field is not None else Any
        problem = next(problems(value, annotation), None)
        if problem is not None:
            raise PydanticCustomError("settings_value", "{problem}", {"problem": problem})
        return value


def problems(value: Any, annotation: Any = Any, path: str = "") -> Iterator[str]:
    """What breaks `Settings`' rules in ``value``, a field typed ``annotation``.

    Args:
        value: the raw value given for the field (a number, text, a list, a table...).
        annotation: the field's type: whether a bool belongs there (`takes_bool`) and
            whether only a bool does (`only_bool`).
        path: where ``value`` sits inside the field (``"high_return"``, ``"x[1].y"``).

    Returns:
        An iterator of messages, one per value refused (none: ``value`` is fine).
    """
    where = f"{path}: " if path else ""
    if isinstance(value, bool | np.bool_):
        if not takes_bool(annotation):
            yield f"{where}{str(bool(value)).lower()} is a bool, where a number is expected"
    elif only_bool(annotation) and value is not None and not isinstance(value, BaseModel):
        yield f"{where}{value!r} is not a bool: give true or false"
    elif isinstance(value, numbers.Real) and not isinstance(value, numbers.Integral):
        if not math.isfinite(float(value)):
            yield f"{where}{value!r} is not a finite number (inf, -inf and nan are refused)"
    elif isinstance(value, dict):
        for key, item in value.items():
            yield from problems(item, _inner(annotation), f"{path}.{key}" if path else str(key))
    elif isinstance(value, list | tuple | set | frozenset | np.ndarray):
        for i, item in enumerate(list(value)):
            yield from problems(item, _inner(annotation), f"{path}[{i}]")


def _inner(annotation: Any) -> Any:
    """The type of a container's items (``dict[str, X]`` -> X, ``tuple[X, X]`` -> X),
    Any where they differ or are unknown."""
    annotation = _bare(annotation)
    args = [a for a in get_args(annotation) if a is not Ellipsis]
    if get_origin(annotation) in (Union, types.UnionType):
        args = [_inner(a) for a in args if get_args(_bare(a))]
    elif get_origin(annotation) is dict:
        args = args[1:]
    return args[0] if args and all(a == args[0] for a in args) else Any


def _bare(annotation: Any) -> Any:
    """``annotation`` without ``Annotated[...]``'s metadata."""
    while get_origin(annotation) is Annotated:
        annotation = get_args(annotation)[0]
    return annotation


def takes_bool(annotation: Any) -> bool:
    """True when a bool may fill a field typed ``annotation`` (bool, Any, a model, text...);
    False for numbers and containers of numbers only."""
    annotation = _bare(annotation)
    origin = get_origin(annotation)
    if origin is Literal:
        return any(isinstance(a, bool) for a in get_args(annotation))
    if origin is not None:
        args = [a for a in get_args(annotation) if a is not Ellipsis]
        return not args or any(takes_bool(a) for a in args)
    if isinstance(annotation, type):
        return annotation is bool or not issubclass(annotation, int | float)
    return True


def only_bool(annotation: Any) -> bool:
    """True when only a bool (or None) may fill a field typed ``annotation``."""
    annotation = _bare(annotation)
    if get_origin(annotation) in (Union, types.UnionType):
        args = [a for a in get_args(annotation) if a is not type(None)]
        return bool(args) and all(only_bool(a) for a in args)
    return annotation is bool
