"""Replays a recorded curriculum (a run's ``curriculum.json``) exactly."""

from __future__ import annotations

import json
from pathlib import Path

from pydantic import Field

from acl_llm.envs import EnvParams

from .base import TeacherError
from .schedule import ScheduleConfig, ScheduleTeacher, Stage


class ReplayConfig(ScheduleConfig):
    curriculum: Path | None = Field(
        None, description="a curriculum.json to replay (instead of inline stages)"
    )


def load_curriculum(path: Path) -> tuple[Stage, ...]:
    """The stages of a ``curriculum.json``; a missing or malformed file raises TeacherError."""
    try:
        data = json.loads(Path(path).read_text())
        return tuple(Stage.model_validate(item) for item in data)
    except (OSError, ValueError, TypeError) as exc:
        raise TeacherError(f"cannot read curriculum {path}: {exc}") from exc


class ReplayTeacher(ScheduleTeacher):
    """Plays back a recorded curriculum in order; asking past its end raises TeacherError."""

    Config = ReplayConfig

    def stages(self) -> list[tuple[EnvParams, int]]:
        cfg = self.config
        assert isinstance(cfg, ReplayConfig)
        stages = load_curriculum(cfg.curriculum) if cfg.curriculum else cfg.stages
        return [(self.family.params(s.params), s.steps) for s in stages]
