"""The LLM teacher through litellm with the offline mock: answers, repairs, retries,
the keep-current fallback under every injected failure, the transcript and its replay."""

from __future__ import annotations

import json
import logging
import math

import httpx
import numpy as np
import pytest
from cliargs import split_argv
from llm_feedback import feedback

from acl_llm.envs import get_family
from acl_llm.teachers import TeacherError, get_teacher
from acl_llm.teachers.llm import LLMConfig, LLMTeacher
from acl_llm.teachers.llm.client import (
    BackoffWait,
    ClientSettings,
    EndpointRefused,
    LLMCallError,
    LLMClient,
    is_transient,
    load_litellm,
    retry_after,
)
from acl_llm.teachers.llm.datablock import has_blocks, strip_blocks
from acl_llm.teachers.llm.mock import FAILURES
from acl_llm.teachers.llm.replay import TranscriptPlayer
from acl_llm.teachers.llm.transcript import redact, summarize

litellm = load_litellm()  # offline: never `import litellm` before this
LUNAR = get_family("lunar-lander")
FAST = {"backoff_base": 0.0, "backoff_max": 0.0, "retry_after_max": 0.0}
ANSWER_FAILURES = ("invalid_json", "out_of_bounds", "empty")
CALL_FAILURES = ("timeout", "rate_limit", "server_error", "connection")


def teacher(model="mock/rules", run_dir=None, seed=0, **options):
    cfg = LLMConfig(model=model, **{**FAST, **options})
    t = LLMTeacher(family=LUNAR, config=cfg, rng=np.random.default_rng(seed))
    t.run_dir = run_dir
    return t


def read(path):
    return [json.loads(line) for line in path.read_text().splitlines()]


def test_registered_and_mock_answers_like_the_rules(tmp_path):
    assert get_teacher("llm") is LLMTeacher
    t = teacher(run_dir=tmp_path)
    first = t.initial()
    assert LUNAR.space.difficulty(first) == pytest.approx(0.2, abs=1e-3)
    rising = feedback(first, [-300.0, -200.0, -100.0, -20.0])
    assert t.next(rising) == first  # still learning: keep, the same object
    flat_low = feedback(first, [-150.0, -150.0, -150.0, -150.0])
    easier = t.next(flat_low)
    assert (LUNAR.space.difficulty(easier) < LUNAR.space.difficulty(first)).all()
    high = feedback(first, [210.0, 220.0, 230.0])
    harder = t.next(high)
    assert (LUNAR.space.difficulty(harder) > LUNAR.space.difficulty(first)).all()
    records = read(tmp_path / "transcript.jsonl")
    assert [r["type"] for r in records] == ["header"] + ["exchange", "decision"] * 4
    ex = records[1]
    assert ex["messages"][0]["role"] == "system" and ex["outcome"] == "ok"
    assert ex["prompt_tokens"] > 0 and ex["completion_tokens"] > 0 and ex["cost_usd"] == 0.0
    assert ex["priced"] is False and ex["model"] == "mock/rules" and ex["latency_s"] >= 0
    s = t.summary()
    assert s["llm_calls"] == 4 and s["llm_fallbacks"] == 0 and len(s["calls"]) == 4
    assert s["total_tokens"] == sum(
        r["prompt_tokens"] + r["completion_tokens"] for r in records if r["type"] == "exchange"
    )


def test_client_settings_are_the_teachers_fields_declared_once():
    """LLMConfig extends ClientSettings: the client is handed the teacher's own values
    (and, for a mock without a seed, the seed drawn from the teacher's generator)."""
    assert set(ClientSettings.model_fields) < set(LLMConfig.model_fields)
    cfg = LLMConfig(model="mock/rules", temperature=0.7, timeout=5.0, retry_attempts=1, seed=11)
    t = LLMTeacher(family=LUNAR, config=cfg, rng=np.random.default_rng(0))
    for name in ClientSettings.model_fields:
        assert getattr(t.client.settings, name) == getattr(cfg, name), name
    drawn = teacher(seed=0).client.settings.seed
    assert drawn is not None and drawn == teacher(seed=0).client.settings.seed
    assert teacher(model="gpt-4o-mini", api_key_env="HOME").client.settings.seed is None
    with pytest.raises(ValueError, match="must not hold credentials"):
        ClientSettings(model="openai/x", api_base="http://user:secret@127.0.0.1:8080/v1")


def test_mock_is_seeded():
    def first_answer(seed):
        t = teacher(seed=seed)
        return t.client.complete(t.builder.initial_messages()).text

    assert first_answer(1) == first_answer(1)
    styles = {first_answer(s)[:3] for s in range(12)}
    assert len(styles) > 1  # bare JSON, fences and prose all occur


@pytest.mark.parametrize("mode", ANSWER_FAILURES)
def test_invalid_answer_is_sent_back_and_repaired(mode, tmp_path):
    t = teacher(f"mock/rules?fail={mode}&times=1", run_dir=tmp_path)
    params = t.initial()
    exchanges = [r for r in read(tmp_path / "transcript.jsonl") if r["type"] == "exchange"]
    assert [e["outcome"] for e in exchanges] == ["invalid", "ok"]
    assert exchanges[0]["error"] and exchanges[0]["params"] is None
    repair = exchanges[1]["messages"]
    assert [m["role"] for m in repair] == ["system", "user", "assistant", "user"]
    assert repair[2]["content"] == exchanges[0]["raw"]
    assert exchanges[0]["error"] in repair[3]["content"]
    assert exchanges[1]["params"] == params.as_dict()


@pytest.mark.parametrize("mode", ANSWER_FAILURES)
def test_repairs_are_bounded_then_the_current_env_is_kept(mode, tmp_path, caplog):
    t = teacher(f"mock/rules?fail={mode}", run_dir=tmp_path, repair_attempts=2)
    with caplog.at_level(logging.WARNING):
        first = t.initial()
    assert first.as_dict() == LUNAR.default_params
    current = LUNAR.params({"gravity": -4.0, "wind_power": 2.0, "turbulence_power": 0.1})
    assert t.next(feedback(current, [-100.0, -90.0, -80.0])) is current
    assert "keeping the current environment" in caplog.text
    decisions = [r for r in read(tmp_path / "transcript.jsonl") if r["type"] == "decision"]
    assert [d["source"] for d in decisions] == ["fallback", "fallback"]
    assert [len(d["calls"]) for d in decisions] == [3, 3]
    s = t.summary()
    assert s["llm_fallbacks"] == 2 and s["llm_invalid_answers"] == 6


@pytest.mark.parametrize("mode", CALL_FAILURES)
def test_transport_errors_are_retried(mode, tmp_path):
    t = teacher(f"mock/rules?fail={mode}&times=2", run_dir=tmp_path, retry_attempts=3)
    t.initial()
    (ex,) = [r for r in read(tmp_path / "transcript.jsonl") if r["type"] == "exchange"]
    assert ex["outcome"] == "ok" and ex["retries"] == 2


@pytest.mark.parametrize("mode", CALL_FAILURES)
def test_retries_are_bounded_then_the_current_env_is_kept(mode, tmp_path):
    t = teacher(f"mock/rules?fail={mode}", run_dir=tmp_path, retry_attempts=2)
    current = LUNAR.params({"gravity": -4.0, "wind_power": 2.0, "turbulence_power": 0.1})
    assert t.next(feedback(current, [-100.0, -90.0, -80.0])) is current
    records = read(tmp_path / "transcript.jsonl")
    (ex,) = [r for r in records if r["type"] == "exchange"]
    assert ex["outcome"] == "call_error" and ex["retries"] == 2 and ex["raw"] is None
    assert records[-1]["source"] == "fallback" and "call failed" in records[-1]["reason"]


def test_every_failure_mode_mixed_never_stops_the_teacher(tmp_path):
    t = teacher(
        f"mock/rules?fail={','.join(FAILURES)}&rate=0.5",
        run_dir=tmp_path,
        retry_attempts=1,
        repair_attempts=1,
    )
    params = t.initial()
    for k in range(8):
        params = t.next(feedback(params, [-100.0 + 10 * i for i in range(k % 4 + 1)]))
        LUNAR.params(params)
    s = t.summary()
    assert s["llm_decisions"] == 9
    assert s["llm_invalid_answers"] + s["llm_call_errors"] + s["llm_retries"] > 0


def test_backoff_honours_retry_after_and_is_bounded():
    slept = []
    client = LLMClient(
        ClientSettings(
            model="mock/rules?fail=rate_limit&times=2&retry_after=7",
            backoff_base=0.5,
            backoff_max=1.0,
            retry_after_max=60,
        ),
        rng=np.random.default_rng(0),
        sleep=slept.append,
    )
    client.complete([{"role": "user", "content": "hi"}])
    assert slept == [7.0, 7.0]
    slept.clear()
    client = LLMClient(
        ClientSettings(
            model="mock/rules?fail=timeout", retry_attempts=4, backoff_base=0.5, backoff_max=1.0
        ),
        rng=np.random.default_rng(0),
        sleep=slept.append,
    )
    with pytest.raises(LLMCallError) as info:
        client.complete([{"role": "user", "content": "hi"}])
    assert info.value.retries == 4 and info.value.transient
    assert len(slept) == 4 and all(0 <= w <= c for w, c in zip(slept, [0.5, 1, 1, 1], strict=True))


def test_error_classes_and_retry_after_headers():
    request = httpx.Request("POST", "http://127.0.0.1/")
    transient = [
        litellm.Timeout(message="t", model="m", llm_provider="p"),
        litellm.APIConnectionError(message="refused", model="m", llm_provider="p"),
        litellm.RateLimitError(message="r", model="m", llm_provider="p"),
        litellm.InternalServerError(message="i", model="m", llm_provider="p"),
        litellm.ServiceUnavailableError(message="s", model="m", llm_provider="p"),
    ]
    final = [
        litellm.AuthenticationError(message="a", model="m", llm_provider="p"),
        litellm.BadRequestError(message="b", model="m", llm_provider="p"),
        litellm.NotFoundError(message="n", model="m", llm_provider="p"),
    ]
    assert all(is_transient(e) for e in transient)
    assert not any(is_transient(e) for e in final)

    def limited(headers):
        return litellm.RateLimitError(
            message="r",
            model="m",
            llm_provider="p",
            response=httpx.Response(429, headers=headers, request=request),
        )

    assert retry_after(limited({"retry-after": "3"})) == 3.0
    assert retry_after(limited({"retry-after-ms": "250"})) == 0.25
    assert 0 <= retry_after(limited({"retry-after": "Wed, 21 Oct 2015 07:28:00 GMT"})) < 1
    assert retry_after(limited({})) is None
    wait = BackoffWait(
        ClientSettings(model="x", backoff_base=0, retry_after_max=2.0), np.random.default_rng(0)
    )

    class State:  # the part of tenacity's RetryCallState the wait reads
        attempt_number = 1
        outcome = type("O", (), {"exception": lambda self: limited({"retry-after": "99"})})()

    assert wait(State()) == 2.0  # capped by retry_after_max


def test_response_format_follows_the_model():
    schema = {"type": "object"}

    def fmt(model, option="auto"):
        client = LLMClient(
            ClientSettings(model=model, response_format=option),
            rng=np.random.default_rng(0),
            schema=schema,
        )
        return client.response_format()

    assert fmt("gpt-4o-mini")["type"] == "json_schema"
    assert fmt("gpt-4o-mini")["json_schema"]["schema"] == schema
    assert fmt("gpt-3.5-turbo") == {"type": "json_object"}
    assert fmt("openai/local", "json_object_schema") == {"type": "json_object", "schema": schema}
    assert fmt("openai/local", "none") is None


@pytest.mark.parametrize(
    "model",
    split_argv(
        "notamodel foo/bar mock/unknown mock/rules?fail=x mock/rules?rate=2 mock/rules?colour=red"
    ),
)
def test_bad_model_strings_fail_at_construction(model):
    with pytest.raises(TeacherError, match="model"):
        teacher(model)


def test_credentials_never_in_settings_and_keys_redacted(monkeypatch):
    with pytest.raises(ValueError, match="credentials"):
        LLMConfig(api_base="http://user:secret@127.0.0.1:8080/v1")
    monkeypatch.setenv("SOME_PROVIDER_API_KEY", "abcdefgh12345678")
    assert (
        redact("auth failed for abcdefgh12345678")
        == "auth failed for [SOME_PROVIDER_API_KEY redacted]"
    )
    assert "sk-proj-" not in redact("Incorrect API key provided: sk-proj-AAAABBBBCCCCDDDD1234")


def test_a_rejected_key_is_not_retried_and_never_written(tmp_path, monkeypatch, caplog):
    monkeypatch.setenv("OPENAI_API_KEY", "sk-SENTINEL-0123456789abcdefghij")
    t = teacher("mock/rules?fail=auth", run_dir=tmp_path, retry_attempts=3)
    with caplog.at_level(logging.WARNING), pytest.raises(EndpointRefused) as info:
        t.initial()  # the model never answered: no retry can fix it, the run stops
    assert "authentication failed (HTTP 401): mock: incorrect API key provided: [" in str(
        info.value
    )
    text = (tmp_path / "transcript.jsonl").read_text()
    (ex,) = [r for r in read(tmp_path / "transcript.jsonl") if r["type"] == "exchange"]
    assert ex["outcome"] == "call_error" and ex["retries"] == 0
    assert ex["refusal"] == "authentication failed"
    assert "AuthenticationError" in ex["error"] and "[OPENAI_API_KEY redacted]" in ex["error"]
    assert "SENTINEL" not in text + caplog.text + str(info.value)


def test_answers_within_rounding_of_the_current_params_keep_it():
    t = teacher()
    current = LUNAR.params({"gravity": -4.123456, "wind_power": 2.0, "turbulence_power": 0.1})
    near = LUNAR.params({"gravity": -4.12, "wind_power": 2.0, "turbulence_power": 0.1})
    far = LUNAR.params({"gravity": -4.0, "wind_power": 2.0, "turbulence_power": 0.1})
    fb = feedback(current, [1.0])
    assert t._snap(near, fb) is current and t._snap(far, fb) is far


def test_transcript_replay_is_exact_and_strict_catches_a_different_prompt(tmp_path):
    t = teacher("mock/rules?fail=invalid_json,timeout&times=1", run_dir=tmp_path)
    first = t.initial()
    fbs = [feedback(first, [-300.0, -200.0, -100.0]), feedback(first, [-150.0] * 4)]
    recorded = [first] + [t.next(fb) for fb in fbs]
    path = tmp_path / "transcript.jsonl"
    player = TranscriptPlayer(path, LUNAR, strict=True)
    assert [player.initial()] + [player.next(fb) for fb in fbs] == recorded
    assert player.summary() == t.summary() == summarize(read(path))
    with pytest.raises(TeacherError, match="holds 3 decisions"):
        player.next(fbs[-1])
    player = TranscriptPlayer(path, LUNAR, strict=True)
    player.initial()
    with pytest.raises(TeacherError, match=r"prompt of decision 1 differs.*line \d+: recorded"):
        player.next(feedback(first, [-300.0, -200.0, -101.0]))
    replay = get_teacher("replay")
    loose = replay(family=LUNAR, config=replay.Config(transcript=path))
    assert loose.initial() == first and loose.horizon(1234) == 1234 and not loose.done()
    assert loose.next(feedback(first, [math.nan])) == recorded[1]  # not strict: no check
    with pytest.raises(TeacherError, match="needs a transcript"):
        replay(family=LUNAR, config=replay.Config(strict=True))
    with pytest.raises(TeacherError, match="not an LLM transcript"):
        (tmp_path / "bad.jsonl").write_text('{"type": "exchange"}\n')
        replay(family=LUNAR, config=replay.Config(transcript=tmp_path / "bad.jsonl"))


def test_strict_replay_of_a_transcript_recorded_before_the_data_blocks(tmp_path):
    """Prompts recorded without data blocks are compared with the rebuilt prose."""
    t = teacher(run_dir=tmp_path)
    first = t.initial()
    fb = feedback(first, [-300.0, -200.0, -100.0])
    recorded = [first, t.next(fb)]
    records = read(tmp_path / "transcript.jsonl")
    for record in records:
        for message in record.get("messages", []):
            assert has_blocks(message["content"]) == (message["role"] != "assistant")
            message["content"] = strip_blocks(message["content"])
    old = tmp_path / "old.jsonl"
    old.write_text("".join(json.dumps(r) + "\n" for r in records))
    player = TranscriptPlayer(old, LUNAR, strict=True)
    assert [player.initial(), player.next(fb)] == recorded
    player = TranscriptPlayer(old, LUNAR, strict=True)
    player.initial()
    with pytest.raises(TeacherError, match=r"prompt of decision 1 differs.*line \d+: recorded"):
        player.next(feedback(first, [-300.0, -200.0, -101.0]))
