"""Property-based tests of the answer parser and the parameter validation: whatever comes
in, the result is valid parameters or the documented error (`AnswerError` for answers,
pydantic's `ValidationError` for parameter dicts), never another exception."""

from __future__ import annotations

import json
import math

from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st
from pydantic import ValidationError

from acl_llm.envs import EnvParams, get_family
from acl_llm.teachers.llm.parse import AnswerError, parse_params

LUNAR = get_family("lunar-lander")
SPECS = {s.name: s for s in LUNAR.space.specs}
NAMES = sorted(SPECS)
SETTINGS = settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])

numbers = (
    st.floats(allow_nan=True, allow_infinity=True)
    | st.integers(min_value=-(10**30), max_value=10**30)
    | st.floats(min_value=-15, max_value=25)
)
scalars = st.none() | st.booleans() | numbers | st.text(max_size=20)
values = st.recursive(
    scalars,
    lambda inner: (
        st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=8), inner, max_size=4)
    ),
    max_leaves=12,
)
keys = st.sampled_from(NAMES) | st.text(max_size=12)
# Mostly the right keys with any values; sometimes keys missing or extra.
param_dicts = st.one_of(
    st.fixed_dictionaries({n: values for n in NAMES}),
    st.fixed_dictionaries({n: numbers for n in NAMES}),
    st.fixed_dictionaries({n: numbers for n in NAMES}, optional={"extra": values}),
    st.dictionaries(keys, values, max_size=5),
)


def in_bounds(name: str, value: object) -> bool:
    """The oracle: what the family's model should accept for one field."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        return False
    try:
        x = float(value)
    except OverflowError:
        return False
    s = SPECS[name]
    if not math.isfinite(x):
        return False
    low_ok = x > s.low if s.low_open else x >= s.low
    high_ok = x < s.high if s.high_open else x <= s.high
    return low_ok and high_ok


def acceptable(obj: object) -> bool:
    return (
        isinstance(obj, dict)
        and sorted(obj) == NAMES
        and all(in_bounds(k, v) for k, v in obj.items())
    )


def check_valid(params: EnvParams, obj: dict) -> None:
    assert isinstance(params, LUNAR.params_model)
    for name, value in params.as_dict().items():
        assert type(value) is float and in_bounds(name, value)
        assert value == float(obj[name])


@SETTINGS
@given(param_dicts)
@example({"gravity": -12, "wind_power": 0, "turbulence_power": 0})  # open bound
@example({"gravity": -11.999, "wind_power": 20, "turbulence_power": 2})
@example({"gravity": 10**400, "wind_power": 0, "turbulence_power": 0})
def test_validation_gives_params_or_a_validation_error(obj):
    try:
        params = LUNAR.params(obj)
    except ValidationError as exc:
        assert not acceptable(obj)
        assert exc.errors()  # names at least one field
        return
    assert acceptable(obj)
    check_valid(params, obj)


@SETTINGS
@given(values)
def test_validation_of_anything_gives_params_or_a_validation_error(obj):
    try:
        LUNAR.params(obj)
    except ValidationError:
        return
    assert acceptable(obj)


wrappers = st.sampled_from(
    [
        "{}",
        "```json\n{}\n```",
        "Here you go: {} Good luck.",
        "{}\n\nAgain: {}",
        "```\n{}\n``` or { not this",
    ]
)


@SETTINGS
@given(param_dicts, wrappers)
@example({"gravity": math.nan, "wind_power": 1, "turbulence_power": 1}, "{}")
@example({"gravity": -1e308 * 10, "wind_power": 1, "turbulence_power": 1}, "{}")
@example({"gravity": 10**400, "wind_power": 1, "turbulence_power": 1}, "{}")
@example({"gravity": [[[[1]]]], "wind_power": {"a": {"b": [None]}}, "turbulence_power": ""}, "{}")
def test_any_json_answer_gives_params_or_an_answer_error(obj, wrapper):
    text = wrapper.replace("{}", json.dumps(obj, allow_nan=True))
    try:
        params = parse_params(text, LUNAR)
    except AnswerError as exc:
        assert str(exc)
        assert not acceptable(obj) or "{ not this" in wrapper
        return
    assert acceptable(obj)
    check_valid(params, obj)


@SETTINGS
@given(st.text() | st.text(alphabet='{}[]":,0123456789.eE-+ \nNaInfity\\tru', max_size=200))
@example("{" * 5000)
@example('{"a": ' + "[" * 100_000 + "]" * 100_000 + "}")
@example('{"gravity": ' + "1" * 5000 + "}")
@example('{"gravity": -5, "wind_power": 1e400, "turbulence_power": 0}')
@example("x" * 200_000)
@example("{" * 40_000 + '"a": 1}')
def test_any_text_gives_params_or_an_answer_error(text):
    try:
        params = parse_params(text, LUNAR)
    except AnswerError as exc:
        assert 0 < len(str(exc)) < 2000  # fit to send back to the model
        return
    assert isinstance(params, LUNAR.params_model)
    assert acceptable(params.as_dict())


@SETTINGS
@given(values)
def test_answers_that_are_not_strings_are_answer_errors(value):
    if isinstance(value, str):
        value = [value]
    try:
        parse_params(value, LUNAR)  # type: ignore[arg-type]
    except AnswerError:
        return
    raise AssertionError("a non-string answer was accepted")
