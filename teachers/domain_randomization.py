"""Domain randomization: a fresh uniform draw of the parameters at every episode.

By default the draws cover the family's whole space; ``box`` narrows some parameters to
a sub-range, e.g. ``{"wind_power": [0, 5]}``, which must lie within the space's bounds.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from pydantic import Field

from acl_llm.envs import EnvParams

from .base import Feedback, Teacher, TeacherConfig, TeacherError


class DomainRandomizationConfig(TeacherConfig):
    box: dict[str, tuple[float, float]] = Field(
        default_factory=dict,
        description="parameter name -> [low, high] to draw from; unlisted ones use the whole range",
    )


class DomainRandomizationTeacher(Teacher[DomainRandomizationConfig]):
    """Uniform parameters within the space (or ``box``) at every episode."""

    decides = "episode"

    def __post_init__(self) -> None:
        super().__post_init__()
        cfg = self.config
        space = self.family.space
        unknown = sorted(set(cfg.box) - set(space.names))
        if unknown:
            raise TeacherError(
                f"dr box: unknown parameter(s) {', '.join(unknown)} "
                f"(known: {', '.join(space.names)})"
            )
        low, high = space.bounds()
        for i, spec in enumerate(space.specs):
            if spec.name not in cfg.box:
                continue
            lo, hi = cfg.box[spec.name]
            if not spec.low <= lo <= hi <= spec.high:
                raise TeacherError(
                    f"dr box: {spec.name} [{lo:g}, {hi:g}] must be an ordered "
                    f"range within {spec.interval()}"
                )
            low[i], high[i] = max(lo, spec.inner_low), min(hi, spec.inner_high)
        self._low, self._high = low, high

    def initial(self) -> EnvParams:
        return self._draw()

    def next(self, feedback: Feedback) -> EnvParams:
        return self._draw()

    def _draw(self) -> EnvParams:
        unit = self.rng.uniform(0.0, 1.0, size=len(self._low))
        return self.family.space.from_unit(unit, (self._low, self._high))  # type: ignore[return-value]

    def summary(self) -> dict[str, Any]:
        return {
            "box": {
                n: [float(lo), float(hi)]
                for n, lo, hi in zip(self.family.space.names, self._low, self._high, strict=True)
            }
        }

    @property
    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """The box actually drawn from (open space bounds pulled inside)."""
        return self._low.copy(), self._high.copy()
