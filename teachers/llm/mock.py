"""Offline mock LLMs: a litellm custom provider serving ``mock/...`` models.

A mock goes through ``litellm.completion`` like any model (litellm routes the ``mock``
provider to `MockLLM` through ``litellm.custom_provider_map``), so the teacher's whole
call path, retries included, is exercised without a network.

``mock/constant`` gives the same valid answer to every request (the easiest environment;
in the ``moves`` answer mode ``easier``): the probe's example of a model that
does not read the report.

``mock/rules`` reads the request's data blocks (`datablock`: the answer mode and the
parameter space; the current parameters and the evaluation returns the report shows),
never the prose of the templates, which users may reword. It applies the paper's rules
with the rules teacher's settings (`rules.RuleConfig`'s defaults, and LunarLander's
return thresholds: the request does not name its family): keep (answering the current
parameters exactly), harder or easier (moving the difficulty of every parameter by the
rules' steps), and a gentle first environment; asked for a move (the ``moves`` answer
mode), it answers the verdict as a move. A request without valid data blocks is
answered with a sentence saying what is wrong with it (`mock_answer` raises
`DataBlockError`). Its answers are JSON, sometimes in a code fence or wrapped in prose,
drawn from a generator seeded by the ``seed`` argument (or ``seed=`` in the model
string), the messages (without their data blocks) and the retry number.

Failures are switched on in the model string, e.g.
``mock/rules?fail=invalid_json,timeout&rate=0.3&times=1&retry_after=0``:

* ``fail``: modes among `FAILURES` (answers: ``invalid_json``, ``out_of_bounds``,
  ``empty``; transport: ``timeout``, ``rate_limit``, ``server_error``, ``connection``;
  not retried: ``auth``, a rejected key whose message quotes ``OPENAI_API_KEY`` the way
  some providers echo keys, to check that nothing written holds it).
* ``rate``: chance that a call fails, one mode drawn uniformly (default 1).
* ``times``: fail only the first N calls of a decision (retries and repairs count).
* ``retry_after``: the Retry-After header of ``rate_limit`` answers, seconds (default 0).
* ``seed``: overrides the request's ``seed``.
"""

from __future__ import annotations

import hashlib
import json
import os
from dataclasses import dataclass
from typing import Any
from urllib.parse import parse_qs

import httpx
import litellm
import numpy as np
from litellm import CustomLLM

from acl_llm.envs import ParamSpace
from acl_llm.envs.lunar_lander import FAMILY as LUNAR_LANDER

from ..rules import RuleConfig, judge_returns, step_level, with_family_thresholds
from .datablock import B, DataBlockError, ReportBlock, TaskBlock, read_block, strip_blocks

PROVIDER = "mock"
BEHAVIOURS = ("rules", "constant")
#: The rules the mock applies: the rules teacher's defaults, with LunarLander's return
#: thresholds (a request does not name its family).
MOCK_RULES = with_family_thresholds(
    RuleConfig(), LUNAR_LANDER.solved_return, LUNAR_LANDER.low_return
)
FAILURES = (
    "invalid_json",
    "out_of_bounds",
    "empty",
    "timeout",
    "rate_limit",
    "server_error",
    "connection",
    "auth",
)


@dataclass(frozen=True)
class MockSpec:
    behaviour: str
    fail: tuple[str, ...] = ()
    rate: float = 1.0
    times: int | None = None
    retry_after: float = 0.0
    seed: int | None = None


def parse_model(model: str) -> MockSpec:
    """The mock named by ``model`` (with or without the ``mock/`` prefix); ValueError if bad."""
    name = model.removeprefix(f"{PROVIDER}/")
    behaviour, _, query = name.partition("?")
    if behaviour not in BEHAVIOURS:
        raise ValueError(f"unknown mock {behaviour!r} (known: {', '.join(BEHAVIOURS)})")
    args = {k: v[-1] for k, v in parse_qs(query, keep_blank_values=True).items()}
    unknown = sorted(set(args) - {"fail", "rate", "times", "retry_after", "seed"})
    if unknown:
        raise ValueError(f"unknown mock option(s) {', '.join(unknown)}")
    fail = tuple(m for m in args.get("fail", "").split(",") if m)
    bad = sorted(set(fail) - set(FAILURES))
    if bad:
        raise ValueError(f"unknown failure mode(s) {', '.join(bad)} (known: {', '.join(FAILURES)})")
    try:
        spec = MockSpec(
            behaviour=behaviour,
            fail=fail,
            rate=float(args.get("rate", 1.0)),
            times=int(args["times"]) if "times" in args else None,
            retry_after=float(args.get("retry_after", 0.0)),
            seed=int(args["seed"]) if "seed" in args else None,
        )
    except ValueError as exc:
        raise ValueError(f"bad mock option value: {exc}") from None
    if not 0.0 <= spec.rate <= 1.0:
        raise ValueError(f"rate must be within [0, 1] (got {spec.rate})")
    return spec


# -- reading the request --------------------------------------------------------------


def request_of(messages: list[dict[str, Any]]) -> tuple[TaskBlock, ReportBlock]:
    """The data blocks of the conversation's first request: the task's (in the system
    message) and the report's (in the first user message). `DataBlockError` when one is
    missing or not valid."""
    return _block(messages, "system", TaskBlock), _block(messages, "user", ReportBlock)


def _block(messages: list[dict[str, Any]], role: str, kind: type[B]) -> B:
    text = next((m["content"] for m in messages if m["role"] == role), None)
    if not isinstance(text, str):
        raise DataBlockError(f"the conversation holds no {role} message")
    try:
        return read_block(text, kind)
    except DataBlockError as exc:
        raise DataBlockError(f"the {role} message: {exc}") from None


# -- answering --------------------------------------------------------------------------


def rules_answer(task: TaskBlock, report: ReportBlock) -> tuple[dict[str, float], str]:
    """(parameters, verdict) the rules give for a request."""
    space = task.param_space()
    current = report.current
    if current is None:
        level = np.full(len(space.specs), MOCK_RULES.start_level)
        return _rounded(space, level), "initial"
    returns = [r for r in report.eval_return if r is not None]
    verdict = judge_returns(returns, MOCK_RULES)
    if verdict == "keep":
        return current, verdict
    level = step_level(space.difficulty(space.model(**current)), verdict, MOCK_RULES)
    return _rounded(space, level), verdict


def mock_answer(
    messages: list[dict[str, Any]], behaviour: str = "rules"
) -> tuple[dict[str, Any], str]:
    """(answer object, verdict) of a mock for the conversation, in the mode it asks for:
    parameters, or a move. ``constant`` always gives the same answer (the easiest
    environment, or a small move easier), whatever the report says. Raises
    `DataBlockError` when a data block of the request is missing or not valid."""
    task, report = request_of(messages)
    moves = task.answer == "moves"
    if behaviour == "constant":
        if moves:
            return {"move": "easier"}, "easier"
        space = task.param_space()
        return _rounded(space, np.zeros(len(space.specs))), "easier"
    params, verdict = rules_answer(task, report)
    if not moves:
        return params, verdict
    if verdict == "initial":  # moves start from the middle: a beginner wants it easier
        return {"move": "much easier"}, verdict
    return {"move": verdict}, verdict


def _rounded(space: ParamSpace, level: np.ndarray) -> dict[str, float]:
    values = space.from_difficulty(level).model_dump()
    return {k: round(v, 3) for k, v in values.items()}


_PROSE = {
    "initial": "A fresh agent needs a forgiving start, so here is a mild setting.",
    "keep": "The evaluation return is still climbing; the agent should stay where it is.",
    "harder": "The return has levelled off, so the environment can get tougher.",
    "easier": "The agent is not making progress; the environment should be eased.",
}


def styled(obj: dict[str, Any], verdict: str, rng: np.random.Generator) -> str:
    """JSON as a chatty model writes it: bare, in a fence, or between sentences."""
    text = json.dumps(obj)
    style = rng.choice(["bare", "fence", "prose"], p=[0.5, 0.25, 0.25])
    if style == "fence":
        return f"```json\n{text}\n```"
    if style == "prose":
        return f"{_PROSE[verdict]}\n\n{text}\n\nThat is my suggestion for the next stage."
    return text


def _failure(mode: str, model: str, answer: dict[str, Any] | None, spec: MockSpec) -> str:
    """The broken answer of an answer failure; raises for a transport failure."""
    request = httpx.Request("POST", "http://127.0.0.1/mock")
    if mode == "timeout":
        raise litellm.Timeout(message="mock: request timed out", model=model, llm_provider=PROVIDER)
    if mode == "rate_limit":
        response = httpx.Response(
            429, headers={"retry-after": f"{spec.retry_after:g}"}, request=request
        )
        raise litellm.RateLimitError(
            message="mock: rate limit reached",
            model=model,
            llm_provider=PROVIDER,
            response=response,
        )
    if mode == "server_error":
        raise litellm.InternalServerError(
            message="mock: internal server error",
            model=model,
            llm_provider=PROVIDER,
            response=httpx.Response(500, request=request),
        )
    if mode == "connection":
        raise litellm.APIConnectionError(
            message="mock: connection refused", model=model, llm_provider=PROVIDER, request=request
        )
    if mode == "auth":
        key = os.environ.get("OPENAI_API_KEY", "")
        raise litellm.AuthenticationError(
            message=f"mock: incorrect API key provided: {key}", model=model, llm_provider=PROVIDER
        )
    if mode == "empty":
        return ""
    text = json.dumps(answer or {"value": 1.0})
    if mode == "invalid_json":
        return text[: max(len(text) // 2, 1)]
    # out_of_bounds: the first value pushed far outside any sensible range
    key = next(iter(answer)) if answer else "value"
    return json.dumps({**(answer or {}), key: 1e6})


def _digest(messages: list[dict[str, Any]]) -> int:
    """The messages' share of the answer's seed. Their data blocks are left out: they
    say what the prose says, and the answers do not change with their format."""
    texts = [(m["role"], m["content"]) for m in messages]
    blob = json.dumps([(r, strip_blocks(c) if isinstance(c, str) else c) for r, c in texts])
    return int.from_bytes(hashlib.sha256(blob.encode()).digest()[:8], "little")


class MockLLM(CustomLLM):
    """The litellm handler of every ``mock/...`` model."""

    def completion(
        self,
        model: str,
        messages: list,
        api_base: str,
        custom_prompt_dict: dict,
        model_response: Any,
        print_verbose: Any,
        encoding: Any,
        api_key: Any,
        logging_obj: Any,
        optional_params: dict,
        acompletion: Any = None,
        litellm_params: Any = None,
        logger_fn: Any = None,
        headers: Any = None,
        timeout: Any = None,
        client: Any = None,
    ) -> Any:
        spec = parse_model(model)
        seed = spec.seed if spec.seed is not None else int(optional_params.get("seed") or 0)
        retry = int(((litellm_params or {}).get("metadata") or {}).get("retry", 0))
        rng = np.random.default_rng([seed, _digest(messages), retry])
        answer: dict[str, Any] | None
        try:
            answer, verdict = mock_answer(messages, spec.behaviour)
            unreadable = ""
        except DataBlockError as exc:  # said in words, as a model that cannot read it
            answer, verdict, unreadable = None, "lost", f"I cannot read this request: {exc}."
        repairs = sum(m["role"] == "assistant" for m in messages)
        failing = (
            bool(spec.fail)
            and rng.random() < spec.rate
            and (spec.times is None or repairs + retry < spec.times)
        )
        if failing:
            text = _failure(str(rng.choice(spec.fail)), model, answer, spec)
        elif answer is None:
            text = unreadable
        else:
            text = styled(answer, verdict, rng)
        model_response.choices[0].message.content = text
        prompt_tokens = litellm.token_counter(model=f"{PROVIDER}/{model}", messages=messages)
        completion_tokens = (
            litellm.token_counter(model=f"{PROVIDER}/{model}", text=text) if text else 0
        )
        model_response.usage = litellm.Usage(
            prompt_tokens=prompt_tokens,
            completion_tokens=completion_tokens,
            total_tokens=prompt_tokens + completion_tokens,
        )
        model_response.model = f"{PROVIDER}/{model}"
        return model_response


def register(lm: Any) -> None:
    """Add the ``mock`` provider to litellm's custom providers (once)."""
    if not any(item.get("provider") == PROVIDER for item in lm.custom_provider_map):
        lm.custom_provider_map.append({"provider": PROVIDER, "custom_handler": MockLLM()})
        lm.utils.custom_llm_setup()
