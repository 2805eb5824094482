"""Reading an LLM's answer: one JSON object, validated by the family's parameter model.

Code fences and prose around the object are tolerated; the same object repeated counts
as one. Everything else is an `AnswerError` whose message is fit to send back to the
model: no JSON object, several different ones, NaN or infinite numbers, strings instead
of numbers, missing or extra keys, values out of bounds, answers too long or nested too
deeply to read. Whatever the text, `parse_params` returns valid parameters or raises
`AnswerError`, nothing else (property-tested in ``tests/test_parse_properties.py``).
"""

from __future__ import annotations

import json
import math
import reprlib
from typing import Any

from pydantic import ValidationError

from acl_llm.envs import EnvFamily, EnvParams


class AnswerError(ValueError):
    """An answer that cannot be used; the message says why, for the model to fix it."""


def _no_constant(name: str) -> float:
    raise AnswerError(f"{name} is not an allowed number; give finite plain numbers")


#: Longest answer read, in characters (a parameter object takes about a hundred).
MAX_ANSWER_CHARS = 100_000
#: Places an object may start at that are tried before giving up.
MAX_CANDIDATES = 200
#: Longest number read, in characters.
MAX_NUMBER_CHARS = 100


def _finite_float(text: str) -> float:
    if len(text) > MAX_NUMBER_CHARS:
        raise AnswerError(f"a number of {len(text)} characters is not a parameter value")
    value = float(text)
    if not math.isfinite(value):
        raise AnswerError(f"{text} is too large to be a number here; give finite numbers")
    return value


def _short_int(text: str) -> int:
    if len(text.lstrip("-")) > MAX_NUMBER_CHARS:
        raise AnswerError(f"a number of {len(text)} digits is not a parameter value")
    return int(text)


_DECODER = json.JSONDecoder(
    parse_constant=_no_constant, parse_float=_finite_float, parse_int=_short_int
)


def extract_object(text: str) -> dict[str, Any]:
    """The single JSON object in ``text``; raises `AnswerError`."""
    if not isinstance(text, str):
        raise AnswerError(f"the answer is a {type(text).__name__}, not text")
    if not text.strip():
        raise AnswerError("the answer was empty; reply with one JSON object")
    if len(text) > MAX_ANSWER_CHARS:
        raise AnswerError(
            f"the answer is {len(text)} characters long; reply with one short JSON object"
        )
    found: list[dict[str, Any]] = []
    first_error: str | None = None
    start, tried = text.find("{"), 0
    while start != -1 and tried < MAX_CANDIDATES:
        tried += 1
        try:
            obj, end = _DECODER.raw_decode(text, start)
        except json.JSONDecodeError as exc:
            first_error = first_error or f"{exc.msg} at line {exc.lineno} column {exc.colno}"
            start = text.find("{", start + 1)
            continue
        except RecursionError:
            raise AnswerError(
                "the answer nests too deeply to read; give one flat JSON object"
            ) from None
        if isinstance(obj, dict):
            found.append(obj)
        start = text.find("{", end)
    if not found:
        detail = f" ({first_error})" if first_error else ""
        raise AnswerError(f"no valid JSON object found in the answer{detail}")
    try:
        distinct = {json.dumps(o, sort_keys=True) for o in found}
    except RecursionError:
        raise AnswerError(
            "the answer nests too deeply to read; give one flat JSON object"
        ) from None
    if len(distinct) > 1:
        raise AnswerError(
            f"the answer holds {len(distinct)} different JSON objects; give exactly one"
        )
    return found[0]


_SHORT = reprlib.Repr()  # keyword arguments need Python 3.12
_SHORT.maxlevel, _SHORT.maxdict, _SHORT.maxlist, _SHORT.maxtuple = 2, 4, 4, 4
_SHORT.maxstring, _SHORT.maxother, _SHORT.maxlong = 60, 60, 40
#: Fields named in one error message at most.
MAX_ERRORS = 10


def describe_validation(exc: ValidationError) -> str:
    """A pydantic error as one line per field: ``field: message (got value)``, values
    shortened so that any answer gives a message fit to send back."""
    parts = []
    errors = exc.errors()
    for err in errors[:MAX_ERRORS]:
        where = ".".join(str(x) for x in err["loc"])[:60] or "answer"
        got = f" (got {_SHORT.repr(err['input'])})" if err["type"] != "missing" else ""
        parts.append(f"{where}: {err['msg']}{got}")
    if len(errors) > MAX_ERRORS:
        parts.append(f"and {len(errors) - MAX_ERRORS} more")
    return "; ".join(parts)


def parse_params(text: str, family: EnvFamily) -> EnvParams:
    """Validated parameters from an answer; raises `AnswerError` naming field and bound."""
    obj = extract_object(text)
    try:
        return family.params(obj)
    except ValidationError as exc:
        raise AnswerError(describe_validation(exc)) from None
