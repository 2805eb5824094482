"""Data blocks: what a request says, for programs, whatever the templates say.

The templates are the user's to edit (`prompts`): their headings, labels and wording
may change at will, so nothing that needs a request's numbers (the offline mock LLM)
may read them out of the prose. `PromptBuilder` writes two lines of its own, each an
HTML comment (markdown shows nothing of it) holding compact JSON:

* at the end of the system message, the same in every request (a server's prompt cache
  keeps it), `TaskBlock`::

    <!-- acl-llm:task {"answer":"params","space":{"gravity":[-12.0,0.0,"()","down"],...}} -->

  ``answer``: the answer mode asked for, ``params`` or ``moves``; ``space``: for every
  parameter ``[low, high, ends, harder]``: its bounds, which ends are included in
  interval notation (``"[]"``, ``"[)"``, ``"(]"``, ``"()"``), and the direction of
  difficulty (``"up"``: higher is harder, ``"down"``);
* in the first user message, before the output tips, `ReportBlock`::

    <!-- acl-llm:report {"current":{"gravity":-5.88,...},"eval_return":[-201.38,...]} -->

  ``current``: the current parameters, null before the first environment;
  ``eval_return``: the evaluation returns of the current environment's points the
  report shows, as its table shows them (rounded alike, null for n/a).

`read_block` gives one back validated and raises `DataBlockError`, saying what is
wrong, when a text holds none, several, or one that is not valid.
"""

from __future__ import annotations

import json
import re
from collections.abc import Sequence
from typing import Any, ClassVar, Literal, TypeVar

from pydantic import BaseModel, ConfigDict, Field, ValidationError, create_model

from acl_llm.envs import EnvParams, ParamSpace, ParamSpec

PREFIX = "acl-llm:"
#: A block of any kind, as a paragraph of its own (``\n\n`` before it).
_PARAGRAPH = re.compile(r"\n\n<!-- " + re.escape(PREFIX) + r"[a-z]+ [^\n]*? -->")

Ends = Literal["[]", "[)", "(]", "()"]
#: One parameter: low, high, which ends are included, the direction of difficulty.
Entry = tuple[float, float, Ends, Literal["up", "down"]]
#: (low end open, high end open) -> ends
_ENDS: dict[tuple[bool, bool], Ends] = {
    (False, False): "[]",
    (False, True): "[)",
    (True, False): "(]",
    (True, True): "()",
}


class DataBlockError(ValueError):
    """A request's data block is missing, unreadable or malformed."""


class Block(BaseModel):
    """A data block; ``KIND`` names it in its line (``acl-llm:KIND``)."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    KIND: ClassVar[str]


class TaskBlock(Block):
    """The system message's block: the answer mode and the parameter space."""

    KIND: ClassVar[str] = "task"
    answer: Literal["params", "moves"]
    space: dict[str, Entry] = Field(min_length=1)

    def param_space(self) -> ParamSpace:
        """The parameter space the block describes (names, bounds, directions)."""
        fields: dict[str, Any] = {}
        for name, (lo, hi, ends, harder) in self.space.items():
            low: dict[str, Any] = {"gt" if ends[0] == "(" else "ge": lo}
            high: dict[str, Any] = {"lt" if ends[1] == ")" else "le": hi}
            extra: dict[str, Any] = {"harder": harder}
            fields[name] = (float, Field(**low, **high, json_schema_extra=extra))
        return ParamSpace(create_model("BlockParams", __base__=EnvParams, **fields))


class ReportBlock(Block):
    """The first user message's block: the current parameters and the returns shown."""

    KIND: ClassVar[str] = "report"
    current: dict[str, float] | None
    eval_return: list[float | None]


B = TypeVar("B", bound=Block)


def entry(spec: ParamSpec) -> Entry:
    """One parameter as the task block holds it."""
    return (spec.low, spec.high, _ENDS[spec.low_open, spec.high_open], spec.harder)


def task_block(space: ParamSpace, answer: str) -> TaskBlock:
    return TaskBlock.model_validate(
        {"answer": answer, "space": {s.name: entry(s) for s in space.specs}}
    )


def report_block(
    current: EnvParams | None = None, eval_return: Sequence[float | None] = ()
) -> ReportBlock:
    """The report block of a feedback request, or (no ``current``) of the first one."""
    return ReportBlock(
        current=None if current is None else current.as_dict(), eval_return=list(eval_return)
    )


def render_block(block: Block) -> str:
    """The block's line: compact JSON in an HTML comment."""
    text = json.dumps(block.model_dump(mode="json"), separators=(",", ":"), allow_nan=False)
    return f"<!-- {PREFIX}{block.KIND} {text} -->"


def read_block(text: str, kind: type[B]) -> B:
    """The ``kind`` block of ``text`` (a system or user message), validated."""
    name = PREFIX + kind.KIND
    found = re.findall(r"<!-- " + re.escape(name) + r" ([^\n]*?) -->", text)
    if not found:
        raise DataBlockError(
            f"it holds no {name} block (a line '<!-- {name} {{...}} -->', which the "
            "prompt builder writes into every request)"
        )
    if len(found) > 1:
        raise DataBlockError(f"it holds {len(found)} {name} blocks, not one")
    try:
        raw = json.loads(found[0])
    except ValueError as exc:
        raise DataBlockError(f"its {name} block is not valid JSON: {exc}") from None
    try:
        return kind.model_validate(raw)
    except ValidationError as exc:
        problems = "; ".join(
            f"{'.'.join(map(str, e['loc'])) or 'block'}: {e['msg']}" for e in exc.errors()
        )
        raise DataBlockError(f"its {name} block is malformed: {problems}") from None


def strip_blocks(text: str) -> str:
    """``text`` without its data block paragraphs: the prose alone."""
    return _PARAGRAPH.sub("", text)


def has_blocks(text: str) -> bool:
    return _PARAGRAPH.search(text) is not None
