"""The ``moves`` answer mode: moves stay inside the bounds and go the way they say,
answers are validated like parameters, and a moves run goes through litellm end to end
(the offline mock and a real HTTP server on loopback), transcript and strict replay
included."""

from __future__ import annotations

import json

import numpy as np
import pytest
from cliargs import split_argv
from hypothesis import given, settings
from hypothesis import strategies as st
from llm_server import FakeLLMServer, content, first_attempts

from acl_llm.envs import get_family
from acl_llm.runner.cli import main
from acl_llm.teachers import Feedback
from acl_llm.teachers.llm import LLMConfig, LLMTeacher
from acl_llm.teachers.llm.moves import (
    MOVES,
    MoveAnswer,
    apply_move,
    move_schema,
    parse_move,
    start_params,
)
from acl_llm.teachers.llm.parse import AnswerError

LUNAR = get_family("lunar-lander")
SPACE = LUNAR.space
levels = st.lists(st.floats(0.0, 1.0), min_size=len(SPACE.specs), max_size=len(SPACE.specs))


@settings(max_examples=300, deadline=None)
@given(
    level=levels,
    move=st.sampled_from(MOVES),
    small=st.floats(1e-6, 1.0),
    large=st.floats(1e-6, 1.0),
)
def test_a_move_always_lands_inside_the_bounds_and_goes_its_way(level, move, small, large):
    here = LUNAR.params(SPACE.from_difficulty(np.array(level)))
    moved = apply_move(LUNAR, here, MoveAnswer(move), small, large)
    SPACE.validate(moved.model_dump())  # every bound holds (open ones included)
    before, after = SPACE.difficulty(here), SPACE.difficulty(moved)
    if move == "keep":
        assert moved == here
    elif move.endswith("harder"):
        assert np.all(after >= before - 1e-9)
    else:
        assert np.all(after <= before + 1e-9)


def test_move_answers_are_validated_with_reasons():
    assert parse_move('{"move": "harder"}') == MoveAnswer("harder")
    assert parse_move('Sure!\n```json\n{"move": "much easier"}\n```') == MoveAnswer("much easier")
    for text, reason in [
        ('{"move": "sideways"}', "move must be one of"),
        ("{}", "got nothing"),
        ('{"move": "keep", "step": "huge"}', "unknown key(s) step"),
        ('{"move": "keep", "gravity": -3}', "unknown key(s) gravity"),
        ("keep", "no valid JSON object"),
    ]:
        with pytest.raises(AnswerError, match=reason.replace("(", r"\(").replace(")", r"\)")):
            parse_move(text)
    assert move_schema()["properties"]["move"]["enum"] == list(MOVES)


def flat_poor(params):
    rows = tuple(
        {
            "step": 500.0 * (i + 1),
            "env_index": 0.0,
            "eval_return_mean": -150.0 - i,
            "eval_return_max": -100.0,
            "eval_return_min": -200.0,
            "eval_length_mean": 200.0,
            "loss": 2.0,
            "q_mean": -1.0,
            "q_max": 0.0,
            "q_min": -3.0,
            "epsilon": 0.3,
        }
        for i in range(6)
    )
    return Feedback(step=3000, env_index=0, params=params, steps_in_env=3000, rows=rows)


def test_moves_through_a_real_http_server_with_an_enum_schema_and_a_repair(tmp_path):
    with FakeLLMServer(first_attempts(content('{"move": "sideways"}'))) as server:
        cfg = LLMConfig(
            model="openai/fake",
            api_base=server.url,
            answer="moves",
            response_format="json_object_schema",
            timeout=5,
            backoff_base=0,
        )
        teacher = LLMTeacher(family=LUNAR, config=cfg, rng=np.random.default_rng(0))
        teacher.run_dir = tmp_path
        first = teacher.initial()
        second = teacher.next(flat_poor(first))
    sent = server.requests[0]["body"]["response_format"]
    assert sent["type"] == "json_object" and sent["schema"] == move_schema()
    middle = SPACE.difficulty(start_params(LUNAR))
    assert np.all(SPACE.difficulty(first) < middle)  # a beginner's start: easier
    assert np.all(SPACE.difficulty(second) < SPACE.difficulty(first))  # flat and poor
    records = [json.loads(x) for x in (tmp_path / "transcript.jsonl").read_text().splitlines()]
    calls = [r for r in records if r["type"] == "exchange"]
    assert [c["outcome"] for c in calls] == ["invalid", "ok", "invalid", "ok"]
    assert "move must be one of" in calls[0]["error"]
    assert calls[1]["move"] == {"move": "much easier"}
    assert records[0]["settings"]["answer"] == "moves"


@pytest.mark.slow
def test_a_moves_compare_with_the_mock_and_its_strict_replay(tmp_path):
    recorded, replayed = tmp_path / "llm", tmp_path / "replay"
    # the smoke preset's 3 decisions at 1,000 steps each, fewer evaluation episodes
    sizes = split_argv(
        "--steps-per-env 1000 --total-steps 3000 --eval-episodes 1 --test-episodes 2"
    )
    assert (
        main(
            [
                *split_argv(
                    "compare --preset smoke --teacher llm --model "
                    "mock/rules?fail=invalid_json,timeout&times=1 --answer moves --teacher-option "
                    "backoff_base=0 --out"
                ),
                str(recorded),
                *sizes,
                "--quiet",
            ]
        )
        == 0
    )
    records = [
        json.loads(x) for x in (recorded / "model1" / "transcript.jsonl").read_text().splitlines()
    ]
    oks = [r for r in records if r["type"] == "exchange" and r["outcome"] == "ok"]
    assert oks and all(r["move"]["move"] in MOVES for r in oks)
    assert all(r["source"] == "llm" for r in records if r["type"] == "decision")
    assert (
        main(
            [
                *split_argv("compare --preset smoke --teacher replay --transcript"),
                str(recorded / "model1" / "transcript.jsonl"),
                *sizes,
                "--strict",
                "--out",
                str(replayed),
                "--quiet",
            ]
        )
        == 0
    )
    for name in ("model1", "model2"):
        assert (replayed / name / "curriculum.json").read_text() == (
            recorded / name / "curriculum.json"
        ).read_text()
