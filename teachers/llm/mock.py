"""Offline mock LLMs: a litellm custom provider serving ``mock/...`` models.

A mock goes through ``litellm.completion`` like any model (litellm routes the ``mock``
provider to `MockLLM` through ``litellm.custom_provider_map``), so the teacher's whole
call path, retries included, is exercised without a network.

``mock/constant`` gives the same valid answer to every request (the easiest environment;
in the ``moves`` answer mode ``easier``): the probe's example of a model that
does not read the report.

``mock/rules`` reads the prompt as a model would: the parameter lines of the system
message (name, range, direction of difficulty, as `prompts.parameter_line` writes them),
the ``Current parameters: {...}`` JSON and the ``eval return`` column of the metrics table
in the first user message. It applies the paper's rules (`rules.judge_returns`): keep
(answering the current parameters exactly), harder or easier (moving the difficulty of
every parameter), and a gentle first environment; asked for a move (the ``moves``
answer mode's tips), it answers the verdict as a move. Its answers are JSON, sometimes in a
code fence or wrapped in prose, drawn from a generator seeded by the ``seed`` argument
(or ``seed=`` in the model string), the messages and the retry number.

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
import re
from dataclasses import dataclass
from typing import Any
from urllib.parse import parse_qs

import httpx
import litellm
import numpy as np
from litellm import CustomLLM
from pydantic import Field, create_model

from acl_llm.envs import EnvParams, ParamSpace

from ..rules import RuleConfig, judge_returns

PROVIDER = "mock"
BEHAVIOURS = ("rules", "constant")
#: The rules' thresholds the mock applies (LunarLander's: it reads no family).
MOCK_RULES = RuleConfig(high_return=200.0, low_return=0.0)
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
#: Difficulty of the first environment and the steps of harder / easier moves.
START_LEVEL, HARDER_STEP, EASIER_STEP = 0.2, 0.15, 0.1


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


# -- reading the prompt -----------------------------------------------------------------

_PARAM_LINE = re.compile(
    r"^- (?P<name>[A-Za-z_]\w*): .*; range (?P<lb>[\[(])(?P<lo>[^,\s]+), (?P<hi>[^\])\s]+)"
    r"(?P<hb>[\])]).*; harder when (?P<dir>higher|lower)\.$",
    re.MULTILINE,
)
_CURRENT = re.compile(r"current parameters:\s*(\{[^{}]*\})", re.IGNORECASE)


def read_space(system: str) -> ParamSpace | None:
    """The parameter space described by the system message, or None if it holds none."""
    fields: dict[str, Any] = {}
    for m in _PARAM_LINE.finditer(system):
        low = {"gt" if m["lb"] == "(" else "ge": float(m["lo"])}
        high = {"lt" if m["hb"] == ")" else "le": float(m["hi"])}
        extra = {"harder": "up" if m["dir"] == "higher" else "down"}
        fields[m["name"]] = (float, Field(**low, **high, json_schema_extra=extra))
    if not fields:
        return None
    return ParamSpace(create_model("MockParams", __base__=EnvParams, **fields))


def read_current(user: str) -> dict[str, float] | None:
    m = _CURRENT.search(user)
    return json.loads(m.group(1)) if m else None


def read_returns(user: str) -> list[float]:
    """The ``eval return`` column of the first markdown table in ``user``."""
    lines = [line.strip() for line in user.splitlines()]
    for i, line in enumerate(lines):
        cells = [c.strip() for c in line.strip("|").split("|")]
        if line.startswith("|") and "eval return" in cells:
            col = cells.index("eval return")
            values = []
            for row in lines[i + 2 :]:
                if not row.startswith("|"):
                    break
                cell = [c.strip() for c in row.strip("|").split("|")][col]
                if cell != "n/a":
                    values.append(float(cell))
            return values
    return []


# -- answering --------------------------------------------------------------------------


def rules_answer(messages: list[dict[str, Any]]) -> tuple[dict[str, float] | None, str]:
    """(parameters, verdict) the rules give for the conversation's first request."""
    system = next((m["content"] for m in messages if m["role"] == "system"), "")
    user = next((m["content"] for m in messages if m["role"] == "user"), "")
    space = read_space(system)
    if space is None:
        return None, "lost"
    current = read_current(user)
    if current is None:
        level = np.full(len(space.specs), START_LEVEL)
        return _rounded(space, level), "initial"
    verdict = judge_returns(read_returns(user), MOCK_RULES)
    if verdict == "keep":
        return current, verdict
    level = space.difficulty(space.model(**current))
    level = level + (HARDER_STEP if verdict == "harder" else -EASIER_STEP)
    return _rounded(space, level), verdict


_MOVES_ASKED = re.compile(r'"move": one of')


def asks_moves(messages: list[dict[str, Any]]) -> bool:
    """True when the request's output tips ask for a move (the ``moves`` answer mode)."""
    user = next((m["content"] for m in messages if m["role"] == "user"), "")
    return bool(_MOVES_ASKED.search(user))


def mock_answer(
    messages: list[dict[str, Any]], behaviour: str = "rules"
) -> tuple[dict[str, Any] | None, str]:
    """(answer object, verdict) of a mock for the conversation, in the mode it asks for:
    parameters, or a move. ``constant`` always gives the same answer (the easiest
    environment, or a small move easier), whatever the report says."""
    moves = asks_moves(messages)
    if behaviour == "constant":
        system = next((m["content"] for m in messages if m["role"] == "system"), "")
        space = read_space(system)
        if space is None:
            return None, "lost"
        if moves:
            return {"move": "easier"}, "easier"
        return _rounded(space, np.zeros(len(space.specs))), "easier"
    params, verdict = rules_answer(messages)
    if params is None or not moves:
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
    blob = json.dumps([(m["role"], m["content"]) for m in messages]).encode()
    return int.from_bytes(hashlib.sha256(blob).digest()[:8], "little")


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
        answer, verdict = mock_answer(messages, spec.behaviour)
        repairs = sum(m["role"] == "assistant" for m in messages)
        failing = (
            bool(spec.fail)
            and rng.random() < spec.rate
            and (spec.times is None or repairs + retry < spec.times)
        )
        if failing:
            text = _failure(str(rng.choice(spec.fail)), model, answer, spec)
        elif answer is None:
            text = "I could not find the environment's parameters in your message."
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
