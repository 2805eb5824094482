"""The ``moves`` answer mode: the model names a direction, the teacher picks the numbers.

In the ``params`` mode (the paper's) the model writes one number per parameter. Small
models copy numbers instead of reading the report, and a server can enforce a choice
among words (an enum in the JSON schema) far better than number bounds. In the
``moves`` mode the model answers ``{"move": M}`` for the whole environment, M one of
`MOVES` (easier or harder by a small step, "much" easier or harder by a large one, or
keep), and `apply_move` turns it into parameters along the family's difficulty axis
(`ParamSpace.difficulty`): every parameter moves by the same share of its range toward
its harder or easier end, clipped inside its bounds. One short key keeps the answer to
a few tokens: a grammar-constrained local model pays seconds for each one.

Before the first environment there are no current parameters: moves start from the
middle of every range (`start_params`).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from acl_llm.envs import EnvFamily, EnvParams, ParamSpace

from .parse import AnswerError, extract_object

MOVES = ("much easier", "easier", "keep", "harder", "much harder")
Move = Literal["much easier", "easier", "keep", "harder", "much harder"]
#: Difficulty of every parameter the first move starts from.
START_LEVEL = 0.5


@dataclass(frozen=True)
class MoveAnswer:
    move: Move

    @property
    def large(self) -> bool:
        return self.move.startswith("much ")

    @property
    def direction(self) -> str:
        """``easier``, ``keep`` or ``harder``."""
        return self.move.removeprefix("much ")

    def as_dict(self) -> dict[str, str]:
        return {"move": self.move}


def move_schema() -> dict[str, Any]:
    """The JSON schema of a move answer: one enum (servers like llama.cpp enforce it)."""
    return {
        "type": "object",
        "properties": {
            "move": {
                "type": "string",
                "enum": list(MOVES),
                "description": "how the difficulty should change",
            }
        },
        "required": ["move"],
        "additionalProperties": False,
    }


def parse_move(text: str) -> MoveAnswer:
    """The move in an answer; raises `AnswerError` with a message fit to send back."""
    obj = extract_object(text)
    extra = sorted(set(obj) - {"move"})
    if extra:
        raise AnswerError(
            f"unknown key(s) {', '.join(map(str, extra))[:200]}; the only key is move"
        )
    move = obj.get("move")
    if move not in MOVES:
        raise AnswerError(f"move must be one of {', '.join(MOVES)} (got {_short(move)})")
    return MoveAnswer(move)


def _short(value: Any) -> str:
    return "nothing" if value is None else json.dumps(value, default=str)[:60]


def start_params(family: EnvFamily) -> EnvParams:
    """Where moves start before the first environment: the middle of every range."""
    space = family.space
    return family.params(space.from_difficulty(np.full(len(space.specs), START_LEVEL)))


def apply_move(
    family: EnvFamily, params: EnvParams, answer: MoveAnswer, small: float, large: float
) -> EnvParams:
    """``params`` moved as ``answer`` says by ``small`` or (``much``) ``large`` shares of
    each range along its difficulty; ``keep`` returns ``params`` unchanged. Always valid."""
    if answer.direction == "keep":
        return params
    space: ParamSpace = family.space
    size = large if answer.large else small
    level = space.difficulty(params) + (size if answer.direction == "harder" else -size)
    return family.params(space.from_difficulty(level))
