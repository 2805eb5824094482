"""Prompts are rendered from the env family, user sets are checked before training,
and the feedback is downsampled and kept within the token budget."""

from __future__ import annotations

import math
import re
import shutil

import pytest
from pydantic import Field

from acl_llm.envs import EnvFamily, EnvParams, get_family
from acl_llm.teachers import EnvRecord, Feedback
from acl_llm.teachers.llm.feedback import (
    FeedbackOptions,
    downsample_indices,
    history_text,
    metrics_text,
)
from acl_llm.teachers.llm.moves import parse_move
from acl_llm.teachers.llm.parse import AnswerError, parse_params
from acl_llm.teachers.llm.prompts import (
    TEMPLATE_NAMES,
    PromptBuilder,
    PromptError,
    PromptSet,
    package_dir,
)


def chars(messages):
    """A stand-in token counter: four characters a token."""
    return sum(len(m["content"]) for m in messages) // 4


def rows_for(env_index, n, start_step=0, every=500, base=-200.0):
    return [
        {
            "step": float(start_step + every * (i + 1)),
            "env_index": float(env_index),
            "eval_return_mean": base + 10 * i,
            "eval_return_max": base + 20 * i,
            "eval_return_min": base,
            "eval_length_mean": 100.0 + i,
            "loss": math.nan if i == 0 else 1.0 / (i + 1),
            "q_mean": -2.0 + i,
            "q_max": 0.0,
            "q_min": -5.0,
            "epsilon": 0.5,
        }
        for i in range(n)
    ]


def feedback_for(family, n_rows=30, n_history=0):
    history, rows = [], []
    params = family.params(family.default_params)
    for k in range(n_history):
        rows += rows_for(k, 3, start_step=1500 * k)
        history.append(EnvRecord(index=k, params=params, steps=1500, final_return=-180.0))
    rows += rows_for(n_history, n_rows, start_step=1500 * n_history)
    return Feedback(
        step=1500 * n_history + 500 * n_rows,
        env_index=n_history,
        params=params,
        steps_in_env=500 * n_rows,
        rows=tuple(rows),
        history=tuple(history),
    )


class FrictionParams(EnvParams):
    friction: float = Field(
        ge=0.1,
        le=5.0,
        description="grip of the wheels on the track",
        json_schema_extra={"unit": "mu", "harder": "down"},
    )
    slope: float = Field(
        gt=-30.0,
        lt=30.0,
        description="tilt of the track",
        json_schema_extra={"unit": "deg", "harder": "up"},
    )


TOY = EnvFamily(
    name="toy-cart",
    params_model=FrictionParams,
    build=lambda p: None,
    description="A toy cart on a track (a made-up family for prompt tests).",
    solved_return=123.0,
    default_params={"friction": 2.0, "slope": 0.0},
)


@pytest.fixture
def lunar():
    return get_family("lunar-lander")


def builder(family, budget=10_000, **options):
    return PromptBuilder(family, PromptSet.load(), FeedbackOptions(**options), budget, chars)


@pytest.mark.parametrize("family", [get_family("lunar-lander"), TOY], ids=["lunar", "toy"])
def test_prompts_carry_every_bound_name_unit_and_meaning_of_the_space(family):
    system, user = builder(family).initial_messages()
    assert system["role"] == "system" and user["role"] == "user"
    assert family.description.strip() in system["content"]
    for spec in family.space.specs:
        line = next(x for x in system["content"].splitlines() if x.startswith(f"- {spec.name}:"))
        assert spec.interval() in line and spec.unit in line and spec.description in line
        assert ("harder when higher" if spec.harder == "up" else "harder when lower") in line
    for spec in family.space.specs:  # the answer's shape: every key with its range
        assert f'"{spec.name}": <number in {spec.interval()}>' in user["content"]
    rules = builder(family).next_messages(feedback_for(family, 4))[1]["content"]
    assert f"{family.solved_return:g} or more" in rules
    for spec in family.space.specs:
        hard = "higher" if spec.harder == "up" else "lower"
        assert f"- {spec.name}: {hard}" in rules
    other = {"lunar-lander": "friction", "toy-cart": "gravity"}[family.name]
    assert other not in system["content"] + user["content"]


@pytest.mark.parametrize("answer", ["params", "moves"])
def test_output_tips_hand_no_answer_to_copy(lunar, answer):
    b = PromptBuilder(lunar, PromptSet.load(), FeedbackOptions(), 10_000, chars, answer=answer)
    for messages in (b.initial_messages(), b.next_messages(feedback_for(lunar, 4))):
        tips = messages[1]["content"].split("How to answer:")[1]
        with pytest.raises(AnswerError):
            parse_params(tips, lunar)
        with pytest.raises(AnswerError):
            parse_move(tips)
    moves = '"move": one of "much easier", "easier", "keep", "harder", "much harder".'
    assert (moves in tips) == (answer == "moves")


def test_gravity_is_harder_when_more_negative():
    rules = builder(get_family("lunar-lander")).next_messages(
        feedback_for(get_family("lunar-lander"), 4)
    )[1]["content"]
    assert "- gravity: lower (more negative) values make the task harder (toward -12)" in rules
    assert "- wind_power: higher values make the task harder (toward 20)" in rules


def test_feedback_prompt_shows_current_params_metrics_and_history(lunar):
    fb = feedback_for(lunar, 30, n_history=2)
    user = builder(lunar).next_messages(fb)[1]["content"]
    assert (
        'Current parameters: {"gravity": -10.0, "wind_power": 0.0, "turbulence_power": 0.0}' in user
    )
    assert "5 of 30 evaluation points shown" in user  # 10 % of 30 is 3, at least min_points
    assert "- eval return: mean -55.00, max 90.00, min -200.00" in user
    assert user.count("- environment ") == 2
    assert "| 3500 | -200.00 | 100.00 | n/a | -2.00 |" in user  # NaN loss shown as n/a


def test_downsampling_keeps_share_first_and_last():
    assert downsample_indices(100, 0.1, 5) == [0, 11, 22, 33, 44, 55, 66, 77, 88, 99]
    assert downsample_indices(3, 0.1, 5) == [0, 1, 2]
    assert downsample_indices(10, 0.1, 1) == [9]
    assert downsample_indices(100, 0.1, 5, max_points=4) == [0, 33, 66, 99]
    assert downsample_indices(0, 0.1, 5) == []
    for n in (7, 50, 333):
        idx = downsample_indices(n, 0.2, 2)
        assert idx[0] == 0 and idx[-1] == n - 1 and len(idx) == math.ceil(0.2 * n)


def test_metrics_and_history_texts(lunar):
    fb = feedback_for(lunar, 20, n_history=3)
    text = metrics_text(fb.current_rows(), FeedbackOptions(share=0.5, min_points=1))
    assert "10 of 20 evaluation points shown" in text
    assert metrics_text([], FeedbackOptions()).startswith("No evaluation point")
    hist = history_text(fb, FeedbackOptions(max_history=1))
    assert "(2 older environments left out)" in hist and "- environment 3:" in hist
    assert "best -180.00" in hist and "first -200.00, last -180.00" in hist
    assert history_text(feedback_for(lunar, 3), FeedbackOptions()).startswith("None")


def test_token_budget_shrinks_history_then_points(lunar):
    fb = feedback_for(lunar, 200, n_history=12)
    full = builder(lunar).next_messages(fb)
    small_budget = chars(full) - 200
    b = builder(lunar, budget=small_budget)
    shrunk = b.next_messages(fb)
    assert chars(shrunk) <= small_budget and b.over_budget == 0
    assert "older environments left out" in shrunk[1]["content"]
    tiny = builder(lunar, budget=chars(b.initial_messages()))
    smallest = tiny.next_messages(fb)
    assert tiny.over_budget == 1  # cannot fit: sent in its smallest form
    assert "2 of 200 evaluation points shown" in smallest[1]["content"]


def test_user_prompt_sets_are_checked(tmp_path):
    for name in TEMPLATE_NAMES:
        shutil.copy(package_dir() / f"{name}.md", tmp_path / f"{name}.md")
    assert PromptSet.load(tmp_path).texts == PromptSet.load().texts
    (tmp_path / "initial_user.md").write_text("Pick the first one for ${env_name}.")
    assert (
        PromptSet.load(tmp_path).render("initial_user", {"env_name": "x"})
        == "Pick the first one for x."
    )
    cases = [
        ("initial_user.md", "Costs $5 per ${env_name}", "write $$ for a dollar sign"),
        ("initial_user.md", "Use ${metrics} now", "unknown placeholder(s) metrics"),
        ("initial_system.md", "No parameters at all", "required placeholder(s) parameters"),
        ("policy_feedback.md", "${metrics} ${typo}", "unknown placeholder(s) typo"),
        ("policy_feedback.md", "${metrics} only", "required placeholder(s) current_params"),
    ]
    for name, text, message in cases:
        original = (tmp_path / name).read_text()
        (tmp_path / name).write_text(text)
        with pytest.raises(PromptError, match=re.escape(message)):
            PromptSet.load(tmp_path)
        (tmp_path / name).write_text(original)
    (tmp_path / "code_feedback.md").unlink()
    with pytest.raises(PromptError, match=re.escape("code_feedback.md is missing")):
        PromptSet.load(tmp_path)
    with pytest.raises(PromptError, match="does not exist"):
        PromptSet.load(tmp_path / "nowhere")
