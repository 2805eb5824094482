"""Teachers that play a fixed list of environments, each for a set number of steps."""

from __future__ import annotations

from typing import Any, TypeVar

from pydantic import ConfigDict, Field

from acl_llm.envs import EnvParams
from acl_llm.envs.settings import Settings

from .base import Feedback, Teacher, TeacherConfig, TeacherError


class Stage(Settings):
    """One entry of a curriculum: parameters and the steps trained on them."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    params: dict[str, float]
    steps: int = Field(ge=1)


class ScheduleConfig(TeacherConfig):
    stages: tuple[Stage, ...] = Field(default=(), description="the curriculum to play")


#: The settings of a schedule teacher: `ScheduleConfig` or a subclass.
ScheduleConfigT = TypeVar("ScheduleConfigT", bound=ScheduleConfig)


class ScheduleTeacher(Teacher[ScheduleConfigT]):
    """Plays ``stages()`` in order: each for its steps, then the next; `done` after the last."""

    def __post_init__(self) -> None:
        super().__post_init__()
        self._plan = self.stages()
        if not self._plan:
            raise TeacherError(f"{type(self).__name__} was given no environments to play")
        self._pos = 0

    def stages(self) -> list[tuple[EnvParams, int]]:
        """The (params, steps) list to play; subclasses reorder or load it."""
        return [(self.family.params(s.params), s.steps) for s in self.config.stages]

    def initial(self) -> EnvParams:
        self._pos = 0
        return self._plan[0][0]

    def horizon(self, default: int) -> int:
        return self._plan[self._pos][1]

    def next(self, feedback: Feedback) -> EnvParams:
        if self.done():
            raise TeacherError(
                f"{type(self).__name__} was asked for environment {self._pos + 2} but holds "
                f"only {len(self._plan)}"
            )
        self._pos += 1
        return self._plan[self._pos][0]

    def done(self) -> bool:
        return self._pos + 1 >= len(self._plan)

    def state_dict(self) -> dict[str, Any]:
        return {**super().state_dict(), "pos": self._pos}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        super().load_state_dict(state)
        self._pos = int(state["pos"])
