"""Parameter spaces: the bounds of an env family's parameters, read from its pydantic model.

The pydantic model of a family is the one place where bounds are written. `ParamSpace`
reads them back (``gt``/``ge``/``lt``/``le`` constraints, ``description``, and the
``unit`` and ``harder`` entries of ``json_schema_extra``) so teachers, prompts and
samplers never repeat a number.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Literal, SupportsFloat, cast

import annotated_types
import numpy as np
from pydantic import BaseModel

#: For an open bound, how far inside (as a share of the range) clipping and sampling stay.
OPEN_MARGIN = 1e-3

#: A box of the parameter space: the lowest and the highest value of every parameter.
Box = tuple[np.ndarray, np.ndarray]


@dataclass(frozen=True)
class ParamSpec:
    """One parameter: its bounds (open or closed), unit, meaning and difficulty direction."""

    name: str
    low: float
    high: float
    low_open: bool
    high_open: bool
    unit: str
    description: str
    harder: Literal["up", "down"]

    @property
    def span(self) -> float:
        return self.high - self.low

    @property
    def inner_low(self) -> float:
        """The lowest value clipping may return."""
        return self.low + OPEN_MARGIN * self.span if self.low_open else self.low

    @property
    def inner_high(self) -> float:
        """The highest value clipping may return."""
        return self.high - OPEN_MARGIN * self.span if self.high_open else self.high

    def clip(self, value: float) -> float:
        return float(min(max(value, self.inner_low), self.inner_high))

    def interval(self) -> str:
        """The bounds in interval notation, e.g. ``(-12, 0)`` or ``[0, 20]``."""
        left = "(" if self.low_open else "["
        right = ")" if self.high_open else "]"
        return f"{left}{self.low:g}, {self.high:g}{right}"


class ParamSpace:
    """The parameters of one pydantic model, in field order."""

    def __init__(self, model: type[BaseModel]) -> None:
        self.model = model
        self.specs: tuple[ParamSpec, ...] = tuple(
            _spec(name, field) for name, field in model.model_fields.items()
        )

    @property
    def names(self) -> list[str]:
        return [s.name for s in self.specs]

    def __getitem__(self, name: str) -> ParamSpec:
        for spec in self.specs:
            if spec.name == name:
                return spec
        raise KeyError(name)

    def json_schema(self) -> dict[str, Any]:
        """The JSON schema of a parameter object (what an LLM is asked to return)."""
        return self.model.model_json_schema()

    def validate(self, values: dict[str, Any]) -> BaseModel:
        """Validated parameters; raises `pydantic.ValidationError` naming field and bound."""
        return self.model.model_validate(values)

    def to_array(self, params: BaseModel) -> np.ndarray:
        return np.array([getattr(params, n) for n in self.names], dtype=np.float64)

    def from_array(self, values: np.ndarray) -> BaseModel:
        """Parameters from a vector, each component clipped inside its bounds."""
        clipped = {s.name: s.clip(float(v)) for s, v in zip(self.specs, values, strict=True)}
        return self.model(**clipped)

    def bounds(self) -> Box:
        """Lowest and highest valid values (open bounds pulled inside by `OPEN_MARGIN`)."""
        return (
            np.array([s.inner_low for s in self.specs]),
            np.array([s.inner_high for s in self.specs]),
        )

    def sample(self, rng: np.random.Generator, n: int | None = None) -> list[BaseModel]:
        """``n`` parameter sets drawn uniformly within the bounds (one if ``n`` is None)."""
        low, high = self.bounds()
        draws = rng.uniform(low, high, size=(1 if n is None else n, len(self.specs)))
        return [self.from_array(row) for row in draws]

    def to_unit(self, params: BaseModel, box: Box | None = None) -> np.ndarray:
        """Each parameter's position in ``box`` (default: `bounds`) as a point of the
        unit cube: 0 at the box's low end, 1 at its high end (not clipped)."""
        low, high = self.bounds() if box is None else box
        unit: np.ndarray = (self.to_array(params) - low) / (high - low)
        return unit

    def from_unit(self, unit: np.ndarray, box: Box | None = None) -> BaseModel:
        """The parameters at the point ``unit`` of the unit cube mapped onto ``box``
        (default: `bounds`), the inverse of `to_unit`; clipped like `from_array`."""
        low, high = self.bounds() if box is None else box
        return self.from_array(low + np.asarray(unit, dtype=np.float64) * (high - low))

    def difficulty(self, params: BaseModel) -> np.ndarray:
        """Each parameter's position from easiest (0) to hardest (1)."""
        pos = self.to_unit(params)
        flip = np.array([s.harder == "down" for s in self.specs])
        levels: np.ndarray = np.where(flip, 1.0 - pos, pos)
        return levels

    def from_difficulty(self, level: np.ndarray) -> BaseModel:
        """Parameters at the given per-parameter difficulty in [0, 1] (clipped)."""
        level = np.clip(np.asarray(level, dtype=np.float64), 0.0, 1.0)
        flip = np.array([s.harder == "down" for s in self.specs])
        return self.from_unit(np.where(flip, 1.0 - level, level))


def _spec(name: str, field: Any) -> ParamSpec:
    low, high = -math.inf, math.inf
    low_open = high_open = False
    for item in field.metadata:
        if isinstance(item, annotated_types.Gt):
            low, low_open = float(cast(SupportsFloat, item.gt)), True
        elif isinstance(item, annotated_types.Ge):
            low, low_open = float(cast(SupportsFloat, item.ge)), False
        elif isinstance(item, annotated_types.Lt):
            high, high_open = float(cast(SupportsFloat, item.lt)), True
        elif isinstance(item, annotated_types.Le):
            high, high_open = float(cast(SupportsFloat, item.le)), False
    if not (math.isfinite(low) and math.isfinite(high)):
        raise TypeError(f"parameter {name!r} needs finite lower and upper bounds")
    extra = field.json_schema_extra or {}
    if not isinstance(extra, dict) or extra.get("harder") not in ("up", "down"):
        raise TypeError(f"parameter {name!r} needs json_schema_extra={{'harder': 'up'|'down'}}")
    return ParamSpec(
        name=name,
        low=low,
        high=high,
        low_open=low_open,
        high_open=high_open,
        unit=str(extra.get("unit", "")),
        description=field.description or "",
        harder=extra["harder"],
    )
