"""Reading an LLM's answer: one JSON object, validated by the family's parameter model.

Code fences and prose around the object are tolerated; the same object repeated counts
as one. Everything else is an `AnswerError` whose message is fit to send back to the
model: no JSON object, several different ones, NaN or infinite numbers, strings instead
of numbers, missing or extra keys, values out of bounds.
"""

from __future__ import annotations

import json
import math
from typing import Any

from pydantic import ValidationError

from acl_llm.envs import EnvFamily, EnvParams


class AnswerError(ValueError):
    """An answer that cannot be used; the message says why, for the model to fix it."""


def _no_constant(name: str) -> float:
    raise AnswerError(f"{name} is not an allowed number; give finite plain numbers")


def _finite_float(text: str) -> float:
    value = float(text)
    if not math.isfinite(value):
        raise AnswerError(f"{text} is too large to be a number here; give finite numbers")
    return value


_DECODER = json.JSONDecoder(parse_constant=_no_constant, parse_float=_finite_float)


def extract_object(text: str) -> dict[str, Any]:
    """The single JSON object in ``text``; raises `AnswerError`."""
    if not text or not text.strip():
        raise AnswerError("the answer was empty; reply with one JSON object")
    found: list[dict[str, Any]] = []
    first_error: str | None = None
    start = text.find("{")
    while start != -1:
        try:
            obj, end = _DECODER.raw_decode(text, start)
        except json.JSONDecodeError as exc:
            first_error = first_error or f"{exc.msg} at line {exc.lineno} column {exc.colno}"
            start = text.find("{", start + 1)
            continue
        if isinstance(obj, dict):
            found.append(obj)
        start = text.find("{", end)
    if not found:
        detail = f" ({first_error})" if first_error else ""
        raise AnswerError(f"no valid JSON object found in the answer{detail}")
    distinct = {json.dumps(o, sort_keys=True) for o in found}
    if len(distinct) > 1:
        raise AnswerError(f"the answer holds {len(distinct)} different JSON objects; "
                          "give exactly one")
    return found[0]


def describe_validation(exc: ValidationError) -> str:
    """A pydantic error as one line per field: ``field: message (got value)``."""
    parts = []
    for err in exc.errors():
        where = ".".join(str(x) for x in err["loc"]) or "answer"
        got = f" (got {err['input']!r})" if err["type"] != "missing" else ""
        parts.append(f"{where}: {err['msg']}{got}")
    return "; ".join(parts)


def parse_params(text: str, family: EnvFamily) -> EnvParams:
    """Validated parameters from an answer; raises `AnswerError` naming field and bound."""
    obj = extract_object(text)
    try:
        return family.params(obj)
    except ValidationError as exc:
        raise AnswerError(describe_validation(exc)) from None
