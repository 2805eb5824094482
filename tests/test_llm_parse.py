"""An LLM answer is one JSON object validated by the family's parameter model."""

from __future__ import annotations

import re

import pytest
from cliargs import split_argv

from acl_llm.envs import get_family
from acl_llm.teachers.llm.parse import AnswerError, parse_params

LUNAR = get_family("lunar-lander")
GOOD = '{"gravity": -5.5, "wind_power": 3, "turbulence_power": 0.25}'
EXPECTED = {"gravity": -5.5, "wind_power": 3.0, "turbulence_power": 0.25}


@pytest.mark.parametrize(
    "text",
    [
        GOOD,
        f"  {GOOD}\n",
        f"```json\n{GOOD}\n```",
        f"```\n{GOOD}\n```",
        f"Here is my choice:\n{GOOD}\nThe wind is kept mild.",
        f"Sure! ```json\n{GOOD}\n``` Let me know how it goes {{ :) }}",
        f"{GOOD}\n\nAgain, the final answer: {GOOD}",
        '{"gravity": -5.5,\n "wind_power": 3.0,\n "turbulence_power": 2.5e-1}',
        '{"turbulence_power": 0.25, "gravity": -5.5, "wind_power": 3}',
    ],
    ids=split_argv(
        "bare spaces fence plain-fence prose prose-and-braces repeated multiline reordered"
    ),
)
def test_answers_accepted(text):
    assert parse_params(text, LUNAR).as_dict() == EXPECTED


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("", "empty"),
        ("   \n ", "empty"),
        ("I would keep the environment as it is.", "no valid JSON object"),
        ('{"gravity": -5.5, "wind_power": 3', "no valid JSON object"),
        ("{gravity: -5.5, wind_power: 3, turbulence_power: 0.2}", "double quotes"),
        ("{'gravity': -5.5, 'wind_power': 3, 'turbulence_power': 0.2}", "no valid JSON object"),
        ('{"gravity": NaN, "wind_power": 3, "turbulence_power": 0.2}', "NaN is not an allowed"),
        ('{"gravity": -Infinity, "wind_power": 3, "turbulence_power": 0.2}', "-Infinity"),
        ('{"gravity": -5, "wind_power": Infinity, "turbulence_power": 0.2}', "Infinity"),
        ('{"gravity": -1e999, "wind_power": 3, "turbulence_power": 0.2}', "too large"),
        (
            '{"gravity": "-5.5", "wind_power": 3, "turbulence_power": 0.2}',
            "gravity: Input should be",
        ),
        ('{"gravity": -5.5, "wind_power": "3 N", "turbulence_power": 0.2}', "wind_power"),
        ('{"gravity": -5.5, "wind_power": true, "turbulence_power": 0.2}', "wind_power"),
        ('{"gravity": -5.5, "wind_power": null, "turbulence_power": 0.2}', "wind_power"),
        ('{"gravity": -5.5, "wind_power": [3], "turbulence_power": 0.2}', "wind_power"),
        ('{"gravity": -5.5, "wind_power": 3}', "turbulence_power: Field required"),
        (
            '{"gravity": -5.5, "wind_power": 3, "turbulence_power": 0.2, "enable_wind": true}',
            "enable_wind: Extra inputs are not permitted",
        ),
        ('{"params": {"gravity": -5.5, "wind_power": 3, "turbulence_power": 0.2}}', "params"),
        (
            '{"gravity": 0, "wind_power": 3, "turbulence_power": 0.2}',
            "gravity: Input should be less",
        ),
        ('{"gravity": -12, "wind_power": 3, "turbulence_power": 0.2}', "greater than -12"),
        (
            '{"gravity": -5.5, "wind_power": 20.5, "turbulence_power": 0.2}',
            "less than or equal to 20",
        ),
        ('{"gravity": -5.5, "wind_power": -1, "turbulence_power": 0.2}', "greater than or equal"),
        ('{"gravity": -5.5, "wind_power": 3, "turbulence_power": 2.01}', "turbulence_power"),
        (
            f'{GOOD} or maybe {{"gravity": -3, "wind_power": 1, "turbulence_power": 0}}',
            "2 different JSON objects",
        ),
        ("[-5.5, 3, 0.25]", "no valid JSON object"),
        ('"-5.5, 3, 0.25"', "no valid JSON object"),
    ],
    ids=lambda v: v[:40] if isinstance(v, str) else v,
)
def test_answers_rejected_with_a_reason(text, message):
    with pytest.raises(AnswerError, match=re.escape(message)):
        parse_params(text, LUNAR)


def test_boundary_values_of_closed_bounds_are_valid():
    params = parse_params('{"gravity": -11.99, "wind_power": 20, "turbulence_power": 0}', LUNAR)
    assert params.as_dict() == {"gravity": -11.99, "wind_power": 20.0, "turbulence_power": 0.0}
