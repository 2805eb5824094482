"""Returns scaled to [0, 1], for teachers whose thresholds are shares of the return range.

GoalGAN's "intermediate difficulty" band, SPDL's performance threshold and the
learning-progress bandit's reweighting all read a return as a number in [0, 1], as the
references read a success rate. `ReturnScale` maps a return there with a fixed
``(low, high)`` range when one is given, or else with the lowest and highest returns
seen so far. While every return seen so far is the same (a range of one point: every
MountainCar episode at -200), there is no information, and every return maps to 0: "not
yet competent". Mapping it to the middle of the range instead would pass SPDL's
performance threshold (0.5) and GoalGAN's band of intermediate difficulty on a student
that never succeeded.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from pydantic import Field, field_validator

from .base import TeacherConfig


class ScaledReturns(TeacherConfig):
    """The ``return_range`` option of teachers that scale returns to [0, 1]."""

    return_range: tuple[float, float] | None = Field(
        None,
        description="returns mapped to 0 and 1 (lower ones to 0, higher ones to 1); "
        "default: the lowest and highest returns seen so far",
    )

    @field_validator("return_range")
    @classmethod
    def _ordered(cls, value: tuple[float, float] | None) -> tuple[float, float] | None:
        if value is not None and not value[0] < value[1]:
            raise ValueError(f"return_range must be [low, high] with low < high (got {value})")
        return value


@dataclass
class ReturnScale:
    """Maps returns onto [0, 1]: with ``fixed`` as given, otherwise by the range seen."""

    fixed: tuple[float, float] | None = None
    low: float = math.inf
    high: float = -math.inf

    def see(self, value: float) -> None:
        """Widen the range seen by one return."""
        self.low, self.high = min(self.low, float(value)), max(self.high, float(value))

    def __call__(self, values: Any) -> np.ndarray:
        """``values`` scaled to [0, 1] (0: not yet competent, while the range seen is
        still a point or empty)."""
        low, high = self.fixed if self.fixed is not None else (self.low, self.high)
        x = np.asarray(values, dtype=np.float64)
        if not high > low:
            return np.zeros_like(x)
        scaled: np.ndarray = np.clip((x - low) / (high - low), 0.0, 1.0)
        return scaled

    def state_dict(self) -> dict[str, float | None]:
        finite = math.isfinite(self.low)
        return {"low": self.low if finite else None, "high": self.high if finite else None}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        if state["low"] is None:
            self.low, self.high = math.inf, -math.inf
        else:
            self.low, self.high = float(state["low"]), float(state["high"])
