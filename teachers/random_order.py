"""The paper's baseline (Model 2): Model 1's environments in a random order."""

from __future__ import annotations

from pydantic import Field

from acl_llm.envs import EnvParams

from .schedule import ScheduleConfig, ScheduleTeacher


class RandomOrderConfig(ScheduleConfig):
    steps_per_env: int | None = Field(
        None, ge=1, description="steps on every environment; None keeps each one's own steps"
    )


class RandomOrderTeacher(ScheduleTeacher[RandomOrderConfig]):
    """Shuffles the given stages with its own generator; optionally a fixed budget each."""

    def stages(self) -> list[tuple[EnvParams, int]]:
        plan = super().stages()
        steps = self.config.steps_per_env
        if steps is not None:
            plan = [(p, steps) for p, _ in plan]
        order = self.rng.permutation(len(plan))
        return [plan[i] for i in order]
