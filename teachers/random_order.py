"""The paper's baseline (Model 2): Model 1's environments in a random order."""

from __future__ import annotations

from pydantic import Field

from acl_llm.envs import EnvParams

from .schedule import ScheduleConfig, ScheduleTeacher


class RandomOrderConfig(ScheduleConfig):
    steps_per_env: int | None = Field(
        None, ge=1, description="steps on every environment; None keeps each one's own steps"
    )


class RandomOrderTeacher(ScheduleTeacher):
    """Shuffles the given stages with its own generator; optionally a fixed budget each."""

    Config = RandomOrderConfig

    def stages(self) -> list[tuple[EnvParams, int]]:
        plan = super().stages()
        cfg = self.config
        assert isinstance(cfg, RandomOrderConfig)
        if cfg.steps_per_env is not None:
            plan = [(p, cfg.steps_per_env) for p, _ in plan]
        order = self.rng.permutation(len(plan))
        return [plan[i] for i in order]
