"""Resuming an LLM-taught run: calls already in transcript.jsonl are answered from it,
not asked again, and the run ends as if never interrupted (SIGKILL included)."""

from __future__ import annotations

import json
import logging
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from cliargs import split_argv
from llm_feedback import feedback
from llm_server import HOLD, FakeLLMServer, content, first_attempts

from acl_llm.envs import get_family
from acl_llm.runner.cli import main
from acl_llm.teachers.llm import LLMConfig, LLMTeacher
from acl_llm.teachers.llm.mock import MockLLM

LUNAR = get_family("lunar-lander")
FAST = {"backoff_base": 0.0, "backoff_max": 0.0, "retry_after_max": 0.0}
SENTINELS = {
    "OPENAI_API_KEY": "sk-SENTINEL-openai-0123456789abcdef",
    "ANTHROPIC_API_KEY": "sk-ant-SENTINEL-0123456789abcdef",
    "HF_TOKEN": "hf_SENTINEL0123456789abcdefghij",
}


def teacher(run_dir, model="mock/rules?fail=invalid_json&times=1"):
    t = LLMTeacher(
        family=LUNAR, config=LLMConfig(model=model, **FAST), rng=np.random.default_rng(3)
    )
    t.run_dir = run_dir
    return t


PATTERNS = [[-300.0, -200.0, -100.0], [-150.0] * 4, [210.0, 220.0, 230.0], [-50.0] * 3]


def run_decisions(t, params, ks):
    """Decisions ``ks`` (1, 2...) from ``params``, on made-up returns of each decision."""
    out = []
    for k in ks:
        params = t.next(feedback(params, PATTERNS[(k - 1) % 4], env_index=k - 1))
        out.append(params)
    return out


@pytest.fixture
def mock_calls(monkeypatch):
    """Counts the requests the offline mock answers."""
    calls = {"n": 0}
    original = MockLLM.completion

    def counting(self, *args, **kwargs):
        calls["n"] += 1
        return original(self, *args, **kwargs)

    monkeypatch.setattr(MockLLM, "completion", counting)
    return calls


def test_calls_in_the_transcript_are_reused_not_asked_again(tmp_path, mock_calls):
    whole = teacher(tmp_path / "whole")
    first = whole.initial()
    expected = [first, *run_decisions(whole, first, [1, 2, 3, 4])]

    a = teacher(tmp_path / "run")
    assert a.initial() == first
    assert run_decisions(a, first, [1]) == expected[1:2]
    state = json.loads(json.dumps(a.state_dict()))  # a checkpoint after decision 1
    assert state["call"] == 4 and state["decision"] == 2  # one repair per decision
    assert run_decisions(a, expected[1], [2, 3]) == expected[2:4]  # ... then killed
    path = tmp_path / "run" / "transcript.jsonl"
    killed = path.read_text()

    b = teacher(tmp_path / "run")  # a new process: resume from the checkpoint
    b.load_state_dict(state)
    mock_calls["n"] = 0
    assert run_decisions(b, expected[1], [2, 3]) == expected[2:4]
    assert mock_calls["n"] == 0  # both decisions answered from the transcript
    assert path.read_text() == killed  # nothing appended twice, nothing lost
    assert b.summary() == a.summary()
    assert run_decisions(b, expected[3], [4]) == expected[4:]  # never made before
    assert mock_calls["n"] == 2  # asked: an invalid answer, then its repair
    records = [json.loads(x) for x in path.read_text().splitlines()]
    assert [r["call"] for r in records if r["type"] == "exchange"] == list(range(10))
    assert [r["decision"] for r in records if r["type"] == "decision"] == list(range(5))


def test_a_line_cut_by_the_kill_is_dropped_and_that_call_asked_again(tmp_path, mock_calls):
    a = teacher(tmp_path)
    first = a.initial()
    state = json.loads(json.dumps(a.state_dict()))
    second = run_decisions(a, first, [1])[0]
    path = tmp_path / "transcript.jsonl"
    text = path.read_text()
    path.write_text(text[: len(text) - 40])  # the last record (decision 1) cut short
    b = teacher(tmp_path)
    b.load_state_dict(state)
    mock_calls["n"] = 0
    assert run_decisions(b, first, [1])[0] == second
    assert mock_calls["n"] == 0  # both exchanges of decision 1 were complete lines
    assert path.read_text() == text


def test_a_transcript_that_no_longer_matches_is_asked_again(tmp_path, mock_calls, caplog):
    a = teacher(tmp_path)
    first = a.initial()
    state = json.loads(json.dumps(a.state_dict()))
    run_decisions(a, first, [1, 2])
    b = teacher(tmp_path)
    b.load_state_dict(state)
    mock_calls["n"] = 0
    other = feedback(first, [-10.0, -5.0, -1.0], env_index=0)  # not what was recorded
    with caplog.at_level(logging.WARNING):
        b.next(other)
    assert "recorded for another request" in caplog.text
    assert mock_calls["n"] == 2
    records = [json.loads(x) for x in (tmp_path / "transcript.jsonl").read_text().splitlines()]
    assert [r["call"] for r in records if r["type"] == "exchange"] == [0, 1, 2, 3]
    assert [r["decision"] for r in records if r["type"] == "decision"] == [0, 1]


# -- end to end: a compare taught through a loopback LLM server, killed and resumed --------

GARBAGE = content('{"gravity": NaN, "wind_power": 3, "turbulence_power": 0.2}')
#: The request held while the run is killed: decision 2's repair (2 requests a decision).
HELD = 5


def args(server, out):
    return [
        *split_argv("compare --preset smoke --teacher llm --model openai/fake --api-base"),
        server.url,
        *split_argv(
            "--timeout 20 --quiet --teacher-option backoff_base=0 --teacher-option backoff_max=0 "
            "--total-steps 1500 --steps-per-env 500 --checkpoint-every 500 --test-envs 2 "
            "--test-episodes 1 --out"
        ),
        str(out),
    ]


def without_latency(data):
    if isinstance(data, dict):
        return {
            k: without_latency(v)
            for k, v in data.items()
            if k not in {"latency_s", "teacher_wait_s"}
        }
    if isinstance(data, list):
        return [without_latency(v) for v in data]
    return data


def records(path):
    return [without_latency(json.loads(x)) for x in path.read_text().splitlines()]


@pytest.mark.slow
def test_sigkill_mid_call_then_resume_reuses_the_transcript(tmp_path, monkeypatch):
    for name, value in SENTINELS.items():
        monkeypatch.setenv(name, value)
    whole, out = tmp_path / "whole", tmp_path / "run"
    with FakeLLMServer(first_attempts(GARBAGE)) as server:
        assert main(args(server, whole)) == 0
        asked_whole = len(server.requests)
        assert asked_whole > HELD

        base = first_attempts(GARBAGE)
        server.script = lambda n, m: HOLD if n == asked_whole + HELD else base(n, m)
        env = {**os.environ, "PYTHONUNBUFFERED": "1"}
        proc = subprocess.Popen(
            [sys.executable, "-m", "acl_llm.runner", *args(server, out)],
            env=env,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        try:
            assert server.holding.wait(120), "the run never reached the held request"
        finally:
            proc.send_signal(signal.SIGKILL)
            proc.wait()
        # A fresh script: asked again, a recorded call would get garbage and need a repair.
        server.script = first_attempts(GARBAGE)
        server.release()
        pointer = json.loads((out / "model1" / "checkpoint" / "latest.json").read_text())
        assert pointer["step"] == 1000  # the checkpoint before decision 2
        transcript = out / "model1" / "transcript.jsonl"
        assert sum(r["type"] == "exchange" for r in records(transcript)) == HELD

        before = len(server.requests)
        time.sleep(0.1)
        assert main(["resume", str(out), "--quiet"]) == 0
        asked_resume = len(server.requests) - before

    # Exchange HELD-1 was made after the checkpoint: answered from the transcript.
    assert asked_resume == asked_whole - HELD
    for name in ("model1/curriculum.json", "model2/curriculum.json", "model1/metrics.jsonl"):
        assert (out / name).read_text() == (whole / name).read_text(), name
    summary = json.loads((out / "summary.json").read_text())
    assert without_latency(summary) == without_latency(
        json.loads((whole / "summary.json").read_text())
    )
    assert summary["model1"]["llm_repairs"] == summary["model1"]["llm_decisions"] > 0
    assert records(transcript) == records(whole / "model1" / "transcript.jsonl")
    for path in [p for p in out.rglob("*") if p.is_file()]:
        assert b"SENTINEL" not in path.read_bytes(), path
