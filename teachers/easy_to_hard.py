"""A fixed easy-to-hard schedule: the hand-made curriculum an ACL teacher should beat.

Every parameter moves together along the family's difficulty axis (`ParamSpace.
from_difficulty`), from ``start`` to ``end`` in ``levels`` equal steps; each environment
is trained for the runner's P_feedback steps. The teacher reads no feedback.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from pydantic import Field, model_validator

from acl_llm.envs import EnvParams

from .base import Feedback, Teacher, TeacherConfig, TeacherError


class EasyToHardConfig(TeacherConfig):
    levels: int = Field(10, ge=1, le=100_000, description="environments in the schedule")
    start: float = Field(0.0, ge=0.0, le=1.0, description="difficulty of the first one")
    end: float = Field(1.0, ge=0.0, le=1.0, description="difficulty of the last one")

    @model_validator(mode="after")
    def _ordered(self) -> EasyToHardConfig:
        if self.end < self.start:
            raise ValueError(f"end ({self.end}) must not be below start ({self.start})")
        return self


class EasyToHardTeacher(Teacher[EasyToHardConfig]):
    """Environments of rising difficulty (``levels`` of them), one per decision point."""

    def __post_init__(self) -> None:
        super().__post_init__()
        cfg = self.config
        space = self.family.space
        width = len(space.names)
        self._plan: list[EnvParams] = [
            self.family.params(space.from_difficulty(np.full(width, level)).model_dump())
            for level in np.linspace(cfg.start, cfg.end, cfg.levels)
        ]
        self._pos = 0

    def initial(self) -> EnvParams:
        self._pos = 0
        return self._plan[0]

    def next(self, feedback: Feedback) -> EnvParams:
        if self.done():
            raise TeacherError(f"easy-to-hard holds {len(self._plan)} environments, no more")
        self._pos += 1
        return self._plan[self._pos]

    def done(self) -> bool:
        return self._pos + 1 >= len(self._plan)

    def state_dict(self) -> dict[str, Any]:
        return {**super().state_dict(), "pos": self._pos}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        super().load_state_dict(state)
        self._pos = int(state["pos"])
