"""Playing back an LLM teacher's ``transcript.jsonl`` decision by decision, offline.

The player answers each decision with the recorded parameters, so a run with the same
settings and seed trains the same curriculum and ends with the same results. In strict
mode it rebuilds every prompt from the feedback with the recorded templates and
settings (the same `PromptBuilder` as the teacher) and raises `TeacherError` at the
first one that differs from the prompt recorded for that decision. A transcript
recorded before prompts held data blocks (`datablock`) is compared with the rebuilt
prompts' prose, their blocks left out.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from acl_llm.envs import EnvFamily, EnvParams

from ..base import Feedback, TeacherError
from .datablock import has_blocks, strip_blocks
from .prompts import MOVE_STEPS, Message, PromptBuilder, PromptSet
from .transcript import read_transcript, summarize


class TranscriptPlayer:
    """The recorded decisions of one transcript, served in order."""

    def __init__(self, path: Path, family: EnvFamily, *, strict: bool = False) -> None:
        self.path = Path(path)
        self.family = family
        self.records = read_transcript(self.path)
        self.header = self.records[0]
        if self.header.get("family") != family.name:
            raise TeacherError(
                f"transcript {path} was recorded on env family "
                f"{self.header.get('family')!r}, not {family.name!r}"
            )
        self.decisions = [r for r in self.records if r["type"] == "decision"]
        if not self.decisions:
            raise TeacherError(f"transcript {path} holds no decision")
        self._first = {
            e["decision"]: e["messages"]
            for e in self.records
            if e["type"] == "exchange" and e["attempt"] == 0
        }
        self.builder = self._builder() if strict else None
        self.pos = 0

    def _builder(self) -> PromptBuilder:
        from .client import load_litellm
        from .teacher import make_builder

        litellm = load_litellm()
        model = self.header["model"]
        fb = self.header["feedback"]
        prompts = PromptSet.from_texts(self.header["templates"], f"transcript {self.path}")
        settings = self.header.get("settings", {})
        steps = (
            settings.get("move_small", MOVE_STEPS[0]),
            settings.get("move_large", MOVE_STEPS[1]),
        )
        return make_builder(
            self.family,
            prompts,
            fb["downsample"],
            fb["min_points"],
            fb["token_budget"],
            lambda messages: int(litellm.token_counter(model=model, messages=messages)),
            settings.get("answer", "params"),
            steps,
        )

    def initial(self) -> EnvParams:
        self.pos = 0
        if self.builder is not None:
            self._check(self.builder.initial_messages())
        return self._params()

    def next(self, feedback: Feedback) -> EnvParams:
        self.pos += 1
        if self.pos >= len(self.decisions):
            raise TeacherError(
                f"transcript {self.path} holds {len(self.decisions)} decisions; "
                f"the run asked for decision {self.pos + 1}"
            )
        if self.builder is not None:
            self._check(self.builder.next_messages(feedback))
        return self._params()

    def summary(self) -> dict[str, Any]:
        return summarize(self.records)

    def _params(self) -> EnvParams:
        return self.family.params(self.decisions[self.pos]["params"])

    def _check(self, messages: list[Message]) -> None:
        index = self.decisions[self.pos]["decision"]
        recorded = self._first.get(index)
        if recorded is None:
            return  # the decision made no call (nothing to compare)
        if not any(has_blocks(m["content"]) for m in recorded):  # recorded before them
            messages = [{**m, "content": strip_blocks(m["content"])} for m in messages]
        problem = first_difference(recorded, messages)
        if problem:
            raise TeacherError(
                f"replay --strict: the prompt of decision {index} differs from "
                f"the one recorded in {self.path}: {problem}"
            )


def first_difference(recorded: list[Message], rebuilt: list[Message]) -> str | None:
    """Where two message lists first differ, in words; None when they are equal."""
    if len(recorded) != len(rebuilt):
        return f"{len(rebuilt)} messages instead of {len(recorded)}"
    for i, (a, b) in enumerate(zip(recorded, rebuilt, strict=True)):
        if a["role"] != b["role"]:
            return f"message {i} is from {b['role']} instead of {a['role']}"
        if a["content"] != b["content"]:
            old, new = a["content"].splitlines(), b["content"].splitlines()
            for n, (x, y) in enumerate(zip(old, new, strict=False)):
                if x != y:
                    return f"message {i} ({a['role']}), line {n + 1}: recorded {x!r}, now {y!r}"
            return f"message {i} ({a['role']}) has {len(new)} lines instead of {len(old)}"
    return None
