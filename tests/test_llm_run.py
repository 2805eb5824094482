"""End to end, offline: a smoke compare taught by the mock LLM (every failure mode on
the first call of each decision), its transcript, a strict replay of it giving the same
curricula and summary, and no API key in anything written."""

from __future__ import annotations

import json

import pytest
from cliargs import split_argv
from wall_time import without_wall_time

from acl_llm.runner.cli import main
from acl_llm.teachers.llm.mock import FAILURES

SENTINELS = {
    "OPENAI_API_KEY": "sk-SENTINEL-openai-0123456789abcdef",
    "ANTHROPIC_API_KEY": "sk-ant-SENTINEL-0123456789abcdef",
    "GEMINI_API_KEY": "SENTINEL-gemini-0123456789",
    "HF_TOKEN": "hf_SENTINEL0123456789abcdefghij",
}


def read_jsonl(path):
    return [json.loads(line) for line in path.read_text().splitlines()]


def without_consecutive_repeats(items):
    return [x for i, x in enumerate(items) if i == 0 or x != items[i - 1]]


@pytest.mark.slow
def test_smoke_compare_with_the_mock_llm_and_its_strict_replay(tmp_path, monkeypatch, capsys):
    for name, value in SENTINELS.items():
        monkeypatch.setenv(name, value)
    recoverable = [f for f in FAILURES if f != "auth"]  # auth errors are not retried
    model = f"mock/rules?fail={','.join(recoverable)}&times=1"
    recorded, replayed = tmp_path / "llm", tmp_path / "replay"
    fast = ["--teacher-option", "backoff_base=0", "--teacher-option", "backoff_max=0"]
    assert (
        main(
            [
                *split_argv("compare --preset smoke --teacher llm --baseline random --model"),
                model,
                *fast,
                "--out",
                str(recorded),
                "--quiet",
            ]
        )
        == 0
    )

    records = read_jsonl(recorded / "model1" / "transcript.jsonl")
    header, exchanges = records[0], [r for r in records if r["type"] == "exchange"]
    decisions = [r for r in records if r["type"] == "decision"]
    assert header["type"] == "header" and header["model"] == model
    assert [e["call"] for e in exchanges] == list(range(len(exchanges)))
    for e in exchanges:
        assert e["messages"] and e["model"] == model and e["latency_s"] >= 0
        assert e["outcome"] in ("ok", "invalid")
        assert (e["params"] is None) == (e["outcome"] != "ok")
        assert e["outcome"] == "ok" or e["error"]
    for d in decisions:  # the first call of every decision failed, and was recovered
        first = exchanges[d["calls"][0]]
        assert d["source"] == "llm"
        assert first["outcome"] == "invalid" or first["retries"] == 1
        assert exchanges[d["calls"][-1]]["params"] == d["params"]
    curriculum = json.loads((recorded / "model1" / "curriculum.json").read_text())
    chosen = without_consecutive_repeats([d["params"] for d in decisions])
    assert [c["params"] for c in curriculum] == chosen[: len(curriculum)]

    summary = json.loads((recorded / "summary.json").read_text())
    m1 = summary["model1"]
    assert m1["llm_decisions"] == len(decisions) == m1["decisions"] + 1
    assert m1["llm_calls"] == len(exchanges) == len(m1["calls"])
    assert (
        m1["total_tokens"]
        == sum(e["prompt_tokens"] + e["completion_tokens"] for e in exchanges)
        > 0
    )
    assert m1["cost_usd"] == 0.0 and m1["llm_fallbacks"] == 0
    report = (recorded / "report.md").read_text()
    assert "### model1: LLM calls" in report and f"total_tokens={m1['total_tokens']}" in report

    assert (
        main(
            [
                *split_argv("compare --preset smoke --teacher replay --transcript"),
                str(recorded / "model1" / "transcript.jsonl"),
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
    again = json.loads((replayed / "summary.json").read_text())
    assert without_wall_time(again) == without_wall_time(summary)
    assert json.loads((replayed / "config.json").read_text())["teacher"] == "replay"

    written = [p for d in (recorded, replayed) for p in d.rglob("*") if p.is_file()]
    assert len(written) >= 20
    for path in written:
        data = path.read_bytes()
        assert b"SENTINEL" not in data, path
    out, err = capsys.readouterr()
    assert "SENTINEL" not in out + err
