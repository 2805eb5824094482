"""Faults of a real HTTP endpoint on loopback: timeouts, 429 with Retry-After, 500s,
refused and dropped connections, malformed responses and garbage answers. Whatever
happens, the teacher answers valid parameters, records every failure in the transcript
and counts retries, repairs and fallbacks in its summary."""

from __future__ import annotations

import json
import time

import numpy as np
import pytest
from cliargs import split_argv
from llm_feedback import feedback as made_up_feedback
from llm_server import (
    DROP,
    HANG,
    FakeLLMServer,
    answer,
    closed_port,
    content,
    first_attempts,
    raw,
    status,
)

from acl_llm.envs import get_family
from acl_llm.runner.cli import main
from acl_llm.teachers.llm import LLMConfig, LLMTeacher
from acl_llm.teachers.llm.client import ModelUnreachable

LUNAR = get_family("lunar-lander")
#: Small timeouts and backoffs keep the file fast.
QUICK = {
    "timeout": 0.3,
    "retry_attempts": 2,
    "repair_attempts": 2,
    "backoff_base": 0.01,
    "backoff_max": 0.02,
    "retry_after_max": 0.2,
}
CURRENT = LUNAR.params({"gravity": -4.0, "wind_power": 2.0, "turbulence_power": 0.1})
GOOD = '{"gravity": -5.5, "wind_power": 3, "turbulence_power": 0.25}'
SENTINEL_KEY = "sk-SENTINEL-openai-0123456789abcdef"


def teacher(url, run_dir, **options):
    cfg = LLMConfig(model="openai/fake", api_base=url, **{**QUICK, **options})
    t = LLMTeacher(family=LUNAR, config=cfg, rng=np.random.default_rng(0))
    t.run_dir = run_dir
    return t


def feedback(params=CURRENT):
    """Four evaluations at -150 on the current environment."""
    return made_up_feedback(params, [-150.0] * 4)


def transcript(run_dir):
    return [json.loads(x) for x in (run_dir / "transcript.jsonl").read_text().splitlines()]


def exchanges(run_dir):
    return [r for r in transcript(run_dir) if r["type"] == "exchange"]


def valid(params):
    """Parameters of the family, within every bound."""
    again = LUNAR.params(params.as_dict())
    for spec in LUNAR.space.specs:
        assert spec.low <= getattr(again, spec.name) <= spec.high
    return again


# -- transport faults: retried, then recovered or a fallback --------------------------------

TRANSPORT = {  # name: (reply, kind of error litellm raises)
    "timeout": (HANG, "Timeout"),
    "rate_limit": (status(429, {"retry-after": "0.05"}), "RateLimitError"),
    "server_error": (status(500), "InternalServerError"),
    "unavailable": (status(503), "ServiceUnavailableError"),
    "dropped_mid_answer": (DROP, "InternalServerError"),
    "body_not_json": (raw(b"<html>Bad gateway</html>"), "InternalServerError"),
    "body_is_an_array": (raw(b"[1, 2, 3]"), "InternalServerError"),
    "no_choices_key": (raw(b'{"id": "x", "object": "chat.completion"}'), "InternalServerError"),
    "empty_choices": (
        raw(
            b'{"id": "x", "object": "chat.completion", "created": 0, '
            b'"model": "fake", "choices": []}'
        ),
        "BadResponse",
    ),
    "content_is_a_number": (content(123), "InternalServerError"),
    "content_is_an_object": (content({"gravity": -5.5}), "InternalServerError"),
}


def failing_first(reply, times):
    """A script: the first ``times`` requests get ``reply``, then answers."""
    return lambda n, messages: reply if n < times else answer(messages)


@pytest.mark.parametrize("mode", list(TRANSPORT))
def test_transport_fault_retried_then_answered(mode, tmp_path):
    reply, kind = TRANSPORT[mode]
    with FakeLLMServer(failing_first(reply, 2)) as server:
        t = teacher(server.url, tmp_path)
        params = valid(t.initial())
        assert len(server.requests) == 3  # no hidden retries below the teacher's own
    (ex,) = exchanges(tmp_path)
    assert ex["outcome"] == "ok" and ex["retries"] == 2 and ex["params"] == params.as_dict()
    assert [f.partition(":")[0] for f in ex["failures"]] == [kind, kind]
    s = t.summary()
    assert s["llm_retries"] == 2 and s["llm_failed_attempts"] == {kind: 2}
    assert s["llm_fallbacks"] == s["llm_repairs"] == s["llm_call_errors"] == 0


@pytest.mark.parametrize("mode", list(TRANSPORT))
def test_transport_fault_that_persists_keeps_the_current_env(mode, tmp_path):
    reply, kind = TRANSPORT[mode]
    with FakeLLMServer(lambda n, messages: reply) as server:
        t = teacher(server.url, tmp_path)
        assert t.next(feedback()) is CURRENT
        assert len(server.requests) == 3
    records = transcript(tmp_path)
    (ex,) = [r for r in records if r["type"] == "exchange"]
    assert ex["outcome"] == "call_error" and ex["retries"] == 2 and kind in ex["error"]
    assert [f.partition(":")[0] for f in ex["failures"]] == [kind] * 3
    assert records[-1]["source"] == "fallback" and "call failed" in records[-1]["reason"]
    s = t.summary()
    assert (s["llm_fallbacks"], s["llm_call_errors"], s["llm_retries"]) == (1, 1, 2)
    assert s["llm_failed_attempts"] == {kind: 3}


def test_refused_connections_stop_the_first_decision_then_keep_the_current_env(tmp_path):
    port = closed_port()
    t = teacher(f"http://127.0.0.1:{port}/v1", tmp_path)
    reached = f"openai/fake cannot be reached at 127.0.0.1:{port}"
    with pytest.raises(ModelUnreachable, match=reached):
        t.initial()  # the first decision: no model at all, so no run
    assert t.next(feedback()) is CURRENT  # a later outage: the current env is kept
    s = t.summary()
    assert s["llm_fallbacks"] == 1 and s["llm_call_errors"] == 2 and s["llm_retries"] == 4
    assert sum(s["llm_failed_attempts"].values()) == 6
    assert all(
        len(e["failures"]) == 3 and "Connection error" in e["error"] for e in exchanges(tmp_path)
    )


def test_retry_after_is_honoured_and_capped(tmp_path):
    slept = []
    for header, expected in (("0.05", 0.05), ("30", QUICK["retry_after_max"])):
        slept.clear()
        with FakeLLMServer(failing_first(status(429, {"retry-after": header}), 1)) as server:
            t = teacher(server.url, tmp_path / header)
            t.client.sleep = lambda s: (slept.append(s), time.sleep(s))
            valid(t.initial())
        assert slept == [pytest.approx(expected)]


# -- garbage answers: sent back for repair, else a fallback ---------------------------------

LONG_PROSE = "Let me think about the landing carefully. " * 5000  # ~210k characters
GARBAGE = {
    "invalid_json": '{"gravity": -5.5, "wind_power": 3,',
    "nan": '{"gravity": NaN, "wind_power": 3, "turbulence_power": 0.2}',
    "infinity": '{"gravity": -5.5, "wind_power": Infinity, "turbulence_power": 0.2}',
    "minus_infinity": '{"gravity": -Infinity, "wind_power": 3, "turbulence_power": 0.2}',
    "overflow": '{"gravity": -1e999, "wind_power": 3, "turbulence_power": 0.2}',
    "huge_integer": '{"gravity": -' + "9" * 5000 + ', "wind_power": 3, "turbulence_power": 0}',
    "strings": '{"gravity": "-5.5", "wind_power": "three", "turbulence_power": "low"}',
    "nested_object": '{"gravity": {"value": -5.5}, "wind_power": 3, "turbulence_power": 0.2}',
    "wrapped_object": '{"params": ' + GOOD + "}",
    "deep_nesting": '{"gravity": ' + "[" * 20_000 + "]" * 20_000 + "}",
    "array": "[-5.5, 3, 0.25]",
    "array_value": '{"gravity": [-5.5], "wind_power": 3, "turbulence_power": 0.2}',
    "missing_key": '{"gravity": -5.5, "wind_power": 3}',
    "extra_key": GOOD[:-1] + ', "main_engine_power": 13}',
    "out_of_bounds": '{"gravity": 5, "wind_power": 100, "turbulence_power": -1}',
    "booleans_and_null": '{"gravity": true, "wind_power": null, "turbulence_power": false}',
    "two_objects": GOOD + ' or {"gravity": -3, "wind_power": 1, "turbulence_power": 0}',
    "empty": "",
    "whitespace": " \n\t ",
    "very_long_prose": LONG_PROSE,
    "very_long_with_json": LONG_PROSE + GOOD,
    "prose_only": "I would keep the environment as it is.",
}


@pytest.mark.parametrize("mode", list(GARBAGE))
def test_garbage_answer_is_repaired(mode, tmp_path):
    text = GARBAGE[mode]
    with FakeLLMServer(first_attempts(content(text))) as server:
        t = teacher(server.url, tmp_path)
        params = valid(t.next(feedback()))
        repair = server.requests[1]["body"]["messages"]
    bad, good = exchanges(tmp_path)
    assert bad["outcome"] == "invalid" and bad["raw"] == text and bad["error"]
    assert good["outcome"] == "ok" and good["attempt"] == 1
    assert good["params"] == params.as_dict() or params is CURRENT
    assert len(repair[-2]["content"]) <= 2100  # a runaway answer is not sent back whole
    assert len(bad["error"]) < 2000
    s = t.summary()
    assert (s["llm_invalid_answers"], s["llm_repairs"], s["llm_fallbacks"]) == (1, 1, 0)


@pytest.mark.parametrize("mode", list(GARBAGE))
def test_garbage_every_time_keeps_the_current_env(mode, tmp_path):
    with FakeLLMServer(lambda n, messages: content(GARBAGE[mode])) as server:
        t = teacher(server.url, tmp_path)
        assert t.next(feedback()) is CURRENT
        assert len(server.requests) == 3
    assert [e["outcome"] for e in exchanges(tmp_path)] == ["invalid"] * 3
    decision = transcript(tmp_path)[-1]
    assert decision["source"] == "fallback" and "invalid answer" in decision["reason"]
    s = t.summary()
    assert (s["llm_invalid_answers"], s["llm_repairs"], s["llm_fallbacks"]) == (3, 2, 1)


# -- a whole run through the CLI against a misbehaving endpoint ------------------------------


@pytest.mark.slow
def test_a_run_against_a_faulty_endpoint_finishes_and_counts_everything(tmp_path, monkeypatch):
    monkeypatch.setenv("OPENAI_API_KEY", SENTINEL_KEY)
    monkeypatch.setenv("ANTHROPIC_API_KEY", "sk-ant-SENTINEL-0123456789abcdef")
    out = tmp_path / "run"
    # Decision 0: a timeout, a dropped connection, then an answer. Decision 1: a 500
    # echoing the key it was sent (as some providers do), a 429, a 500: a fallback.
    # Decision 2: NaN, then a very long text: a fallback. Model 2 asks nothing.
    plan = [
        HANG,
        DROP,
        None,
        "echo",
        status(429, {"retry-after": "0.01"}),
        status(500),
        content(GARBAGE["nan"]),
        content(GARBAGE["very_long_prose"]),
    ]
    with FakeLLMServer() as server:

        def script(n, messages):
            reply = plan[n] if n < len(plan) else None
            if reply == "echo":
                return status(500, message=f"invalid key {server.requests[n]['auth']}")
            return reply or answer(messages)

        server.script = script
        code = main(
            [
                *split_argv("compare --preset smoke --teacher llm --model openai/fake --api-base"),
                server.url,
                *split_argv(
                    "--timeout 0.5 --total-steps 1500 --steps-per-env 500 --test-envs 2 "
                    "--test-episodes 1 --quiet --out"
                ),
                str(out),
                *[
                    f"--teacher-option={k}={v}"
                    for k, v in {**QUICK, "timeout": 0.5, "repair_attempts": 1}.items()
                ],
            ]
        )
        assert code == 0
        assert SENTINEL_KEY in server.requests[3]["auth"]  # the key was in play
    for name in ("model1", "model2"):
        for stage in json.loads((out / name / "curriculum.json").read_text()):
            LUNAR.params(stage["params"])
    records = transcript(out / "model1")
    ex = [r for r in records if r["type"] == "exchange"]
    decisions = [r for r in records if r["type"] == "decision"]
    assert [d["source"] for d in decisions] == ["llm", "fallback", "fallback"]
    assert [e["outcome"] for e in ex] == ["ok", "call_error", "invalid", "invalid"]
    kinds = [f.partition(":")[0] for e in ex for f in e["failures"]]
    assert kinds == [
        "Timeout",
        "InternalServerError",
        "InternalServerError",
        "RateLimitError",
        "InternalServerError",
    ]
    assert "[OPENAI_API_KEY redacted]" in ex[1]["failures"][0]
    m1 = json.loads((out / "summary.json").read_text())["model1"]
    assert m1["llm_retries"] == 4 and m1["llm_repairs"] == 1 and m1["llm_fallbacks"] == 2
    assert m1["llm_invalid_answers"] == 2 and m1["llm_call_errors"] == 1
    assert m1["llm_failed_attempts"] == {
        "InternalServerError": 3,
        "RateLimitError": 1,
        "Timeout": 1,
    }
    for path in [p for p in out.rglob("*") if p.is_file()]:
        assert b"SENTINEL" not in path.read_bytes(), path
