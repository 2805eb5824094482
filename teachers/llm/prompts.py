"""The five prompt templates and the messages built from them.

Templates are ``string.Template`` files (``$name`` or ``${name}``; ``$$`` for a dollar
sign) named after the parts of the prompt: ``initial_system``, ``initial_user``,
``code_output_tips``, ``code_feedback`` and ``policy_feedback``, each with the ``.md``
suffix, and ``code_output_moves`` (the output tips of the ``moves`` answer mode; a user
set may leave it out). The package's own set lives in ``acl_llm.prompts``; a user set is
a directory holding the same files.

Every number, name, unit and meaning a template shows comes from the env family (its
`ParamSpace` and description) or from the feedback: nothing about an environment is
typed into a template. Placeholders each template may use are listed in `PLACEHOLDERS`;
an unknown one, a missing required one, or a missing file is a `PromptError` raised when
the set is loaded, before any training.

`PromptBuilder` is the one place where messages are put together; the LLM teacher and
the strict transcript replay both use it, so a replay rebuilds byte-identical prompts.
It also writes the data blocks (`datablock`) into every request, whatever the templates
say: the task's at the end of the system message, the report's before the output tips.
"""

from __future__ import annotations

import importlib
import json
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from string import Template
from typing import Any

import numpy as np

from acl_llm.envs import EnvFamily, ParamSpace, ParamSpec

from ..base import Feedback, TeacherError
from .datablock import ReportBlock, render_block, report_block, task_block
from .feedback import (
    FeedbackOptions,
    downsample_indices,
    history_text,
    metrics_text,
    params_text,
    rows_note,
    shown_number,
    shown_rows,
)
from .moves import MOVES, start_params

TEMPLATE_NAMES = (
    "initial_system",
    "initial_user",
    "code_output_tips",
    "code_feedback",
    "policy_feedback",
)
#: Templates a user set may leave out (the package's are used): the output tips of the
#: ``moves`` answer mode, used instead of ``code_output_tips`` in that mode.
OPTIONAL_NAMES = ("code_output_moves",)
#: The output tips of each answer mode.
TIPS = {"params": "code_output_tips", "moves": "code_output_moves"}
SUFFIX = ".md"

#: Filled from the env family; every template may use them.
STATIC = (
    "env_name",
    "env_description",
    "n_params",
    "parameters",
    "parameter_names",
    "example",
    "answer_shape",
    "schema",
    "solved_return",
    "difficulty_rules",
    "moves",
    "small_step",
    "large_step",
    "start_params",
)
#: Filled from the feedback at a decision; only the feedback templates may use them.
DYNAMIC = ("current_params", "step", "steps_in_env", "env_number", "metrics", "history")
#: template -> (allowed placeholders, required placeholders)
PLACEHOLDERS: dict[str, tuple[frozenset[str], frozenset[str]]] = {
    "initial_system": (frozenset(STATIC), frozenset({"parameters"})),
    "initial_user": (frozenset(STATIC), frozenset()),
    "code_output_tips": (frozenset(STATIC), frozenset()),
    "code_output_moves": (frozenset(STATIC), frozenset({"moves"})),
    "code_feedback": (frozenset(STATIC + DYNAMIC), frozenset({"difficulty_rules"})),
    "policy_feedback": (frozenset(STATIC + DYNAMIC), frozenset({"metrics", "current_params"})),
}

#: Put before the output tips when an answer was rejected (then the model answers again).
REPAIR_INTRO = "Your last answer could not be used: {error}\nAnswer again."
#: Characters of a rejected answer sent back in a repair request at most.
REPAIR_ECHO_CHARS = 2000


class PromptError(TeacherError):
    """A prompt set cannot be used (missing file, unknown or missing placeholder)."""


@dataclass(frozen=True)
class PromptSet:
    """The five templates, checked; ``source`` says where they came from."""

    texts: dict[str, str]
    source: str

    @classmethod
    def load(cls, directory: Path | str | None = None) -> PromptSet:
        """The package's templates, or those of ``directory``; raises `PromptError`."""
        if directory is None:
            root = package_dir()
            source = "package"
        else:
            root = Path(directory)
            source = str(directory)
            if not root.is_dir():
                raise PromptError(f"prompts directory {directory} does not exist")
        texts = {}
        for name in TEMPLATE_NAMES + OPTIONAL_NAMES:
            path = root / f"{name}{SUFFIX}"
            if not path.is_file() and name in OPTIONAL_NAMES:
                continue
            if not path.is_file():
                raise PromptError(f"prompt file {name}{SUFFIX} is missing from {source}")
            texts[name] = path.read_text(encoding="utf-8")
        return cls.from_texts(texts, source)

    @classmethod
    def from_texts(cls, texts: dict[str, str], source: str = "recorded") -> PromptSet:
        """A set from template texts (e.g. those recorded in a transcript), checked; an
        optional template it lacks is the package's."""
        missing = [n for n in TEMPLATE_NAMES if n not in texts]
        if missing:
            raise PromptError(f"prompt set {source} lacks {', '.join(missing)}")
        texts = dict(texts)
        for name in OPTIONAL_NAMES:
            if name not in texts:
                texts[name] = (package_dir() / f"{name}{SUFFIX}").read_text(encoding="utf-8")
        names = TEMPLATE_NAMES + OPTIONAL_NAMES
        for name in names:
            check_template(name, texts[name], source)
        return cls({n: texts[n] for n in names}, source)

    def render(self, name: str, values: dict[str, str]) -> str:
        return Template(self.texts[name]).substitute(values).strip()


def package_dir() -> Path:
    """The directory of the package's templates (``acl_llm.prompts``, a namespace package:
    its path may also hold an editable install's placeholder entry, which is skipped)."""
    package = importlib.import_module("acl_llm.prompts")
    for entry in package.__path__:
        if Path(entry).is_dir():
            return Path(entry)
    raise PromptError("the package's prompt templates (acl_llm.prompts) are not installed")


def check_template(name: str, text: str, source: str) -> None:
    """Raise `PromptError` for a malformed template or unknown/missing placeholders."""
    template = Template(text)
    where = f"prompt {name}{SUFFIX} ({source})"
    if not template.is_valid():
        raise PromptError(
            f"{where}: a '$' must start a placeholder like ${{name}}; write $$ for a dollar sign"
        )
    allowed, required = PLACEHOLDERS[name]
    used = set(template.get_identifiers())
    unknown = sorted(used - allowed)
    if unknown:
        raise PromptError(
            f"{where}: unknown placeholder(s) {', '.join(unknown)} "
            f"(allowed: {', '.join(sorted(allowed))})"
        )
    lacking = sorted(required - used)
    if lacking:
        raise PromptError(f"{where}: required placeholder(s) {', '.join(lacking)} missing")


# -- what the family says ---------------------------------------------------------------


def _ends(spec: ParamSpec) -> str:
    if spec.low_open and spec.high_open:
        return "both ends excluded"
    if not (spec.low_open or spec.high_open):
        return "both ends included"
    return "lower end excluded" if spec.low_open else "upper end excluded"


def parameter_line(spec: ParamSpec) -> str:
    """One parameter: name, meaning, unit, range and direction of difficulty."""
    unit = f"; unit {spec.unit}" if spec.unit else ""
    harder = "higher" if spec.harder == "up" else "lower"
    return (
        f"- {spec.name}: {spec.description}{unit}; range {spec.interval()}, {_ends(spec)}; "
        f"harder when {harder}."
    )


def difficulty_line(spec: ParamSpec) -> str:
    if spec.harder == "up":
        hard, easy, hard_end, easy_end = "higher", "lower", spec.high, spec.low
    else:
        hard, easy, hard_end, easy_end = "lower", "higher", spec.low, spec.high
    if spec.harder == "down" and spec.high <= 0:
        hard += " (more negative)"
    return (
        f"- {spec.name}: {hard} values make the task harder (toward {hard_end:g}), "
        f"{easy} values make it easier (toward {easy_end:g})."
    )


def response_schema(space: ParamSpace) -> dict[str, Any]:
    """The JSON schema of an answer: one number per parameter within its bounds."""
    props: dict[str, Any] = {}
    for s in space.specs:
        prop: dict[str, Any] = {"type": "number", "description": s.description}
        prop["exclusiveMinimum" if s.low_open else "minimum"] = s.low
        prop["exclusiveMaximum" if s.high_open else "maximum"] = s.high
        props[s.name] = prop
    return {
        "type": "object",
        "properties": props,
        "required": list(space.names),
        "additionalProperties": False,
    }


def example_answer(space: ParamSpace) -> str:
    """A valid answer: the middle of every range, rounded (the ``example`` placeholder,
    kept for user templates; the package's tips do not show it, as a small model copies
    it instead of deciding)."""
    middle = space.from_difficulty(np.full(len(space.specs), 0.5)).model_dump()
    return json.dumps({k: round(v, 2) for k, v in middle.items()})


def answer_shape(space: ParamSpace) -> str:
    """The shape of an answer, not an answer: ``{"name": <number in (lo, hi)>, ...}``."""
    inner = ", ".join(f'"{s.name}": <number in {s.interval()}>' for s in space.specs)
    return "{" + inner + "}"


#: Shares of each range a small and a large move take (the LLM teacher's defaults).
MOVE_STEPS = (0.1, 0.25)


def static_values(
    family: EnvFamily, move_steps: tuple[float, float] = MOVE_STEPS
) -> dict[str, str]:
    space = family.space
    return {
        "answer_shape": answer_shape(space),
        "moves": ", ".join(f'"{m}"' for m in MOVES),
        "small_step": f"{move_steps[0]:.0%}",
        "large_step": f"{move_steps[1]:.0%}",
        "start_params": params_text(start_params(family)),
        "env_name": family.name,
        "env_description": family.description.strip(),
        "n_params": str(len(space.specs)),
        "parameters": "\n".join(parameter_line(s) for s in space.specs),
        "parameter_names": ", ".join(space.names),
        "example": example_answer(space),
        "schema": json.dumps(response_schema(space)),
        "solved_return": f"{family.solved_return:g}",
        "difficulty_rules": "\n".join(difficulty_line(s) for s in space.specs),
    }


# -- messages ---------------------------------------------------------------------------

Message = dict[str, str]
TokenCounter = Callable[[list[Message]], int]


@dataclass
class PromptBuilder:
    """Messages for the initial request, for each feedback, and for a repair.

    ``count_tokens`` measures a message list (the teacher passes litellm's token counter
    for its model). A feedback prompt over ``token_budget`` tokens is shrunk step by step
    (fewer earlier environments, then fewer evaluation points) until it fits; when even
    the smallest form is over, it is sent anyway and ``over_budget`` counts it.
    """

    family: EnvFamily
    prompts: PromptSet
    options: FeedbackOptions
    token_budget: int
    count_tokens: TokenCounter
    over_budget: int = 0
    #: The answer mode (`TIPS`): its output tips end every request.
    answer: str = "params"
    move_steps: tuple[float, float] = MOVE_STEPS

    def __post_init__(self) -> None:
        if self.answer not in TIPS:
            raise PromptError(f"unknown answer mode {self.answer!r} (known: {', '.join(TIPS)})")
        self._tips = TIPS[self.answer]
        self._static = static_values(self.family, self.move_steps)
        task = render_block(task_block(self.family.space, self.answer))
        self._system = self.prompts.render("initial_system", self._static) + "\n\n" + task

    def initial_messages(self) -> list[Message]:
        user = self._user(("initial_user",), self._static, report_block())
        return [{"role": "system", "content": self._system}, {"role": "user", "content": user}]

    def next_messages(self, feedback: Feedback) -> list[Message]:
        messages: list[Message] = []
        for options in self._shrinking(feedback):
            values = {**self._static, **self._dynamic(feedback, options)}
            # The rules first: the system prompt and the rules are the same in every
            # request, so a server's prompt cache (llama.cpp's) reuses them; the report
            # after them, then its data block and the answer's shape last.
            data = self._data(feedback, options)
            user = self._user(("code_feedback", "policy_feedback"), values, data)
            messages = [
                {"role": "system", "content": self._system},
                {"role": "user", "content": user},
            ]
            if self.count_tokens(messages) <= self.token_budget:
                return messages
        self.over_budget += 1
        return messages

    def repair_messages(self, messages: list[Message], answer: str, error: str) -> list[Message]:
        """``messages`` plus the rejected answer and a request to answer again."""
        tips = self.prompts.render(self._tips, self._static)
        if len(answer) > REPAIR_ECHO_CHARS:  # a runaway answer is not sent back whole
            answer = (
                f"{answer[:REPAIR_ECHO_CHARS]}\n[... answer cut here: "
                f"{len(answer)} characters in all]"
            )
        return [
            *messages,
            {"role": "assistant", "content": answer},
            {"role": "user", "content": REPAIR_INTRO.format(error=error) + "\n\n" + tips},
        ]

    def _user(self, names: tuple[str, ...], values: dict[str, str], data: ReportBlock) -> str:
        """The templates ``names``, the report's data block, then the output tips."""
        parts = [self.prompts.render(n, values) for n in names]
        tips = self.prompts.render(self._tips, values)
        return "\n\n".join([*parts, render_block(data), tips])

    def _data(self, feedback: Feedback, options: FeedbackOptions) -> ReportBlock:
        """The report block of a feedback request: the returns its table shows."""
        shown = shown_rows(feedback.current_rows(), options)
        returns = [shown_number(row.get("eval_return_mean")) for row in shown]
        return report_block(feedback.params, returns)

    def _dynamic(self, feedback: Feedback, options: FeedbackOptions) -> dict[str, str]:
        return {
            "current_params": params_text(feedback.params),
            "step": str(feedback.step),
            "steps_in_env": str(feedback.steps_in_env),
            "env_number": str(feedback.env_index + 1),
            "metrics": rows_note(feedback) + metrics_text(feedback.current_rows(), options),
            "history": history_text(feedback, options),
        }

    def _shrinking(self, feedback: Feedback) -> list[FeedbackOptions]:
        """The configured options, then ever smaller ones (history first, then points)."""
        base = self.options
        n_hist = len(feedback.history)
        n_rows = len(feedback.current_rows())
        steps = [base]
        for keep in (8, 4, 2, 1, 0):
            if keep < n_hist:
                steps.append(replace(base, max_history=keep))
        points = len(downsample_indices(n_rows, base.share, base.min_points, base.max_points))
        while points > 2:
            points = max(points // 2, 2)
            steps.append(
                replace(base, max_history=0, share=0.0, min_points=points, max_points=points)
            )
        return steps
