"""Replays a recorded run exactly: a curriculum (a run's ``curriculum.json``, or inline
stages) environment by environment, or an LLM teacher's ``transcript.jsonl`` decision by
decision (``transcript``; ``strict`` also checks every rebuilt prompt against the
recorded one)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from pydantic import Field

from acl_llm.envs import EnvParams

from .base import Feedback, Teacher, TeacherError
from .schedule import ScheduleConfig, ScheduleTeacher, Stage


class ReplayConfig(ScheduleConfig):
    curriculum: Path | None = Field(
        None, description="a curriculum.json to replay (instead of inline stages)"
    )
    transcript: Path | None = Field(
        None, description="an LLM teacher's transcript.jsonl to replay decision by decision"
    )
    strict: bool = Field(
        False, description="with transcript: fail when a rebuilt prompt differs from the record"
    )


def load_curriculum(path: Path) -> tuple[Stage, ...]:
    """The stages of a ``curriculum.json``; a missing or malformed file raises TeacherError."""
    try:
        data = json.loads(Path(path).read_text())
        return tuple(Stage.model_validate(item) for item in data)
    except (OSError, ValueError, TypeError) as exc:
        raise TeacherError(f"cannot read curriculum {path}: {exc}") from exc


class ReplayTeacher(ScheduleTeacher[ReplayConfig]):
    """Plays back a recorded curriculum in order; asking past its end raises TeacherError.

    With ``transcript`` it decides like the recorded LLM teacher did: every P_feedback
    steps, answering each decision with the recorded parameters.
    """

    def __post_init__(self) -> None:
        cfg = self.config
        self._player = None
        if cfg.transcript is None:
            if cfg.strict:
                raise TeacherError("strict replay needs a transcript (--transcript FILE)")
            super().__post_init__()
            return
        if cfg.curriculum is not None or cfg.stages:
            raise TeacherError("replay either a transcript or a curriculum, not both")
        Teacher.__post_init__(self)  # the settings' check; no schedule to load
        from .llm.replay import TranscriptPlayer

        self._player = TranscriptPlayer(cfg.transcript, self.family, strict=cfg.strict)

    def stages(self) -> list[tuple[EnvParams, int]]:
        cfg = self.config
        stages = load_curriculum(cfg.curriculum) if cfg.curriculum else cfg.stages
        return [(self.family.params(s.params), s.steps) for s in stages]

    def initial(self) -> EnvParams:
        return self._player.initial() if self._player else super().initial()

    def next(self, feedback: Feedback) -> EnvParams:
        return self._player.next(feedback) if self._player else super().next(feedback)

    def horizon(self, default: int) -> int:
        return default if self._player else super().horizon(default)

    def done(self) -> bool:
        return False if self._player else super().done()

    def summary(self) -> dict[str, Any]:
        """A transcript replay reports the recorded teacher's figures under its name, so
        its summary.json is the recorded run's; config.json tells that it was a replay."""
        if self._player:
            return {"teacher": "llm", **self._player.summary()}
        return super().summary()

    def state_dict(self) -> dict[str, Any]:
        if self._player:
            return {"rng": self.rng.bit_generator.state, "pos": self._player.pos}
        return super().state_dict()

    def load_state_dict(self, state: dict[str, Any]) -> None:
        if self._player:
            self.rng.bit_generator.state = state["rng"]
            self._player.pos = int(state["pos"])
            return
        super().load_state_dict(state)
