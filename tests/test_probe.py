"""``runner probe``: the suite, its scoring on the mock models in both answer modes, its
files, a probe through a real HTTP server, and the exit code of bad input."""

from __future__ import annotations

import json
from collections import Counter

import pytest
from cliargs import split_argv
from llm_server import FakeLLMServer

from acl_llm.envs import get_family
from acl_llm.runner.cli import main
from acl_llm.runner.cli.probe import probe
from acl_llm.teachers.llm.probe_suite import (
    DECISIONS,
    KINDS,
    Outcome,
    build_suite,
    direction,
    score,
)

LUNAR = get_family("lunar-lander")
KEYS = {
    "model",
    "answer_mode",
    "n",
    "accuracy",
    "per_class",
    "confusion",
    "constant_share",
    "invalid_share",
    "latency_s",
    "tokens",
    "chance",
    "flags",
    "minutes",
    "cases",
}


def test_the_suite_is_fixed_balanced_and_covers_every_kind():
    cases = build_suite(LUNAR)
    again = build_suite(LUNAR)
    assert len(cases) >= 60 and [c.name for c in cases] == [c.name for c in again]
    assert [c.feedback for c in cases] == [c.feedback for c in again]
    counts = Counter(c.expected for c in cases)
    assert set(counts) == set(DECISIONS) and max(counts.values()) - min(counts.values()) <= 1
    assert {c.kind for c in cases} == {"first-decision", *KINDS}
    assert cases[0].feedback is None and cases[0].expected == "easier"
    collapse = next(c for c in cases if c.kind == "collapse-after-switch")
    assert collapse.feedback is not None and collapse.feedback.history


def test_scoring_counts_invalid_answers_apart_and_flags_a_constant_model():
    cases = build_suite(LUNAR)[:6]
    some = cases[1].reference
    outcomes = [Outcome(some, {"a": 1}, 1.0, 10, 2)] * 5 + [Outcome(None, None, 3.0, 10, 0)]
    result = score(LUNAR, cases, outcomes)
    assert result["invalid_share"] == pytest.approx(1 / 6)
    assert result["answered"]["invalid"] == 1
    assert result["constant_share"] == pytest.approx(5 / 6)
    assert result["latency_s"] == {"median": 1.0, "max": 3.0}
    assert result["tokens"] == {"prompt": 60, "completion": 10}
    assert direction(LUNAR, some, some) == "keep"
    assert "chance" in result["flags"]


@pytest.mark.parametrize("answer", ["params", "moves"])
def test_mock_rules_passes_and_mock_constant_scores_chance_and_is_flagged(tmp_path, answer):
    good = probe(LUNAR, {"model": "mock/rules", "answer": answer}, tmp_path / "rules")
    assert good["accuracy"] >= 0.9 and good["flags"] == [] and good["invalid_share"] == 0
    assert all(r >= 0.8 for r in good["per_class"].values())
    bad = probe(LUNAR, {"model": "mock/constant", "answer": answer}, tmp_path / "constant")
    assert bad["accuracy"] == pytest.approx(bad["chance"])
    assert bad["constant_share"] == 1.0 and {"constant", "chance"} <= set(bad["flags"])
    for run, result in (("rules", good), ("constant", bad)):
        written = json.loads((tmp_path / run / "probe.json").read_text())
        assert set(written) >= KEYS and written["answer_mode"] == answer
        assert written["n"] == len(written["cases"]) == len(build_suite(LUNAR))
        assert set(written["latency_s"]) == {"median", "max"}
        text = (tmp_path / run / "probe.md").read_text()
        assert f"accuracy {result['accuracy']:.2f}" in text
        assert ("Flagged" in text) == (run == "constant")
        records = (tmp_path / run / "transcript.jsonl").read_text().splitlines()
        assert sum(json.loads(r)["type"] == "decision" for r in records) == written["n"]


def test_probe_through_a_real_http_server(tmp_path, capsys):
    with FakeLLMServer() as server:  # answers as the rules do, over HTTP
        assert (
            main(
                [
                    *split_argv("probe --model openai/fake --api-base"),
                    server.url,
                    *split_argv(
                        "--answer moves --teacher-option response_format=json_object --out"
                    ),
                    str(tmp_path / "p"),
                    "--quiet",
                ]
            )
            == 0
        )
    assert len(server.requests) == len(build_suite(LUNAR))
    line = capsys.readouterr().out.splitlines()[0]
    assert line.startswith("openai/fake (moves): accuracy 1.00 (chance 0.34), 0 invalid")
    assert json.loads((tmp_path / "p" / "probe.json").read_text())["accuracy"] == 1.0


def test_bad_input_is_exit_2_before_anything_is_written(tmp_path, capsys):
    out = tmp_path / "p"
    not_gguf = tmp_path / "model.gguf"
    not_gguf.write_bytes(b"not a model")
    for argv in (
        ["--model", "mock/nonsense"],
        ["--teacher-option", "answer=sideways"],
        ["--teacher-option", "timeout=-1"],
        ["--env", "no-such-env"],
        ["--model", "no-provider-model"],
        # the embedded server's flags, as compare's: checked before anything is written
        ["--model", "local", "--gguf", str(tmp_path / "missing.gguf")],
        ["--model", "local", "--gguf", str(not_gguf)],
        ["--model", "mock/rules", "--server-threads", "2"],
        ["--model", "local", "--server-threads", "0"],
    ):
        assert main(["probe", *argv, "--out", str(out), "--quiet"]) == 2, argv
        assert "runner probe: error:" in capsys.readouterr().err
        assert not out.exists()
    out.mkdir()
    (out / "x").write_text("taken")
    assert main(["probe", "--model", "mock/rules", "--out", str(out), "--quiet"]) == 2
    with pytest.raises(SystemExit) as exc:
        main(["probe", "--answer", "sideways", "--out", str(out)])
    assert exc.value.code == 2


def test_an_interrupted_probe_scores_the_cases_answered_so_far(tmp_path, monkeypatch):
    import acl_llm.runner.cli.probe as probe_module

    real, asked = probe_module.ask, []
    stop_at = None

    def ask_then_stop(teacher, case, index, total):
        if index == (11 if stop_at is None else stop_at):
            raise KeyboardInterrupt
        asked.append(case.kind)
        return real(teacher, case, index, total)

    monkeypatch.setattr(probe_module, "ask", ask_then_stop)
    with pytest.raises(KeyboardInterrupt):
        probe(LUNAR, {"model": "mock/rules"}, tmp_path / "p")
    written = json.loads((tmp_path / "p" / "probe.json").read_text())
    assert written["complete"] is False and written["n"] == 11
    assert written["n_suite"] == len(build_suite(LUNAR))
    assert set(asked) == {"first-decision", *KINDS}  # the kinds come interleaved
    assert "Interrupted: 11 of" in (tmp_path / "p" / "probe.md").read_text()
    stop_at = 2  # two cases: some right decisions not asked at all
    with pytest.raises(KeyboardInterrupt):
        probe(LUNAR, {"model": "mock/rules"}, tmp_path / "q")
    written = json.loads((tmp_path / "q" / "probe.json").read_text())
    assert written["per_class"]["harder"] is None
    assert "| harder | n/a |" in (tmp_path / "q" / "probe.md").read_text()
