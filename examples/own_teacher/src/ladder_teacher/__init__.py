"""A teacher of your own: climb a difficulty ladder while the learner keeps up.

At every decision point (every P_feedback steps) it reads the last evaluation return:
at or above ``threshold`` (default: the family's "low" return) it moves one ``step`` up
the family's difficulty axis, below it half a step down. Install this folder
(`pip install examples/own_teacher`) and `runner list` shows `ladder`; then
`runner compare --teacher ladder --baseline random --teacher-option step=0.25 --out runs/ladder`.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from pydantic import Field

from acl_llm.envs import EnvParams
from acl_llm.teachers import Feedback, Teacher, TeacherConfig


class LadderConfig(TeacherConfig):
    step: float = Field(0.2, gt=0.0, le=1.0, description="difficulty added after a pass")
    threshold: float | None = Field(
        None, description="eval return that counts as a pass (None: the family's low_return)"
    )


class LadderTeacher(Teacher[LadderConfig]):
    """Up one step after a pass, down half a step after a miss."""

    def __post_init__(self) -> None:
        super().__post_init__()
        self._level = 0.0

    def initial(self) -> EnvParams:
        self._level = 0.0
        return self._params()

    def next(self, feedback: Feedback) -> EnvParams:
        rows = feedback.current_rows()
        threshold = self.config.threshold
        if threshold is None:
            threshold = self.family.low_return
        if rows and rows[-1]["eval_return_mean"] >= threshold:
            self._level = min(1.0, self._level + self.config.step)
        else:
            self._level = max(0.0, self._level - self.config.step / 2)
        return self._params()

    def _params(self) -> EnvParams:
        space = self.family.space
        level = np.full(len(space.names), self._level)
        return self.family.params(space.from_difficulty(level).model_dump())

    def state_dict(self) -> dict[str, Any]:
        return {**super().state_dict(), "level": self._level}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        super().load_state_dict(state)
        self._level = float(state["level"])
