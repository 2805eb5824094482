"""Every script in examples/ runs as a user would run it (short settings), so none goes stale."""

from __future__ import annotations

import json
import logging
import os
import runpy
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
from cliargs import split_argv
from llm_server import FakeLLMServer

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"


def run_example(name: str, monkeypatch: pytest.MonkeyPatch, *argv: str) -> dict[str, Any]:
    monkeypatch.setattr(sys, "argv", [str(EXAMPLES / name), *argv])
    return runpy.run_path(str(EXAMPLES / name), run_name="__main__")


def test_cleanrl_loop_builds_a_curriculum(monkeypatch: pytest.MonkeyPatch, capsys: Any) -> None:
    namespace = run_example("cleanrl_dqn.py", monkeypatch)
    env = namespace["env"]
    assert env.done and len(env.rows) == namespace["TOTAL_STEPS"] // namespace["EVAL_EVERY"]
    assert env.rows[0]["eval_return_mean"] >= -200.0
    assert sum(c["steps"] for c in env.curriculum) == namespace["TOTAL_STEPS"]
    assert env.decisions == namespace["TOTAL_STEPS"] // 500 - 1
    assert str(env.curriculum) in capsys.readouterr().out


def test_cleanrl_loop_repeats_itself(monkeypatch: pytest.MonkeyPatch, capsys: Any) -> None:
    """Two runs of the example end with the same network: torch is seeded too."""
    runs = [run_example("cleanrl_dqn.py", monkeypatch, "300")["q"] for _ in range(2)]
    first, second = (q.state_dict() for q in runs)
    assert runs[0] is not runs[1] and first.keys() == second.keys()
    for key in first:
        assert (first[key] == second[key]).all(), key


def test_sb3_ppo_trains_on_a_curriculum(monkeypatch: pytest.MonkeyPatch, capsys: Any) -> None:
    pytest.importorskip("stable_baselines3")
    namespace = run_example("sb3_ppo.py", monkeypatch, "512")
    env = namespace["env"]
    assert namespace["model"].num_timesteps == 512
    assert sum(c["steps"] for c in env.curriculum) == 512 and len(env.curriculum) > 1
    assert "trained 512 steps over" in capsys.readouterr().out


def test_own_family_is_taught_by_a_teacher(monkeypatch: pytest.MonkeyPatch, capsys: Any) -> None:
    namespace = run_example("own_family.py", monkeypatch)
    lengths = [c["params"]["length"] for c in namespace["env"].curriculum]
    assert len(set(lengths)) > 1 and all(0.2 <= x <= 2.0 for x in lengths)
    assert "environments, pole half-lengths" in capsys.readouterr().out


def test_llm_example_records_every_exchange(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path, capsys: Any
) -> None:
    transcript_dir = tmp_path / "transcript"
    transcript_dir.mkdir()
    with FakeLLMServer() as server:
        argv = ["--api-base", server.url, "--model", "openai/fake", "--steps", "2500"]
        namespace = run_example(
            "llm_local_server.py", monkeypatch, *argv, "--transcript-dir", str(transcript_dir)
        )
        requests = len(server.requests)
    lines = (transcript_dir / "transcript.jsonl").read_text().splitlines()
    assert requests >= 3 and len(lines) >= 3  # the initial choice and two decisions
    assert len(namespace["env"].curriculum) >= 1
    assert "transcript:" in capsys.readouterr().out


def test_llm_example_runs_against_a_llama_cpp_server(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    """llama.cpp's server answers ``{}`` under a bare json_object: the example's
    ``--response-format json_object_schema`` hands it the schema, so every decision is
    the model's (none kept by a fallback). No INFO line of httpx per call reaches the log."""
    argv = ["--model", "openai/fake", "--steps", "2500", "--transcript-dir", str(tmp_path)]
    caplog.set_level(logging.INFO)
    import litellm  # noqa: F401  (imported first: its own logging set-up has run)

    # as a litellm that leaves httpx's logger alone (1.111 sets it to WARNING itself)
    monkeypatch.setattr(logging.getLogger("httpx"), "level", logging.NOTSET)
    with FakeLLMServer.llama_cpp() as server:
        run_example(
            "llm_local_server.py",
            monkeypatch,
            "--api-base",
            server.url,
            "--response-format",
            "json_object_schema",
            *argv,
        )
        formats = [r["body"].get("response_format") for r in server.requests]
    records = [
        json.loads(line) for line in (tmp_path / "transcript.jsonl").read_text().splitlines()
    ]
    decisions = [r for r in records if r["type"] == "decision"]
    assert len(decisions) >= 3 and all(d["source"] == "llm" for d in decisions)
    assert all(f is not None and "schema" in f for f in formats)
    assert not [r for r in caplog.records if r.name.startswith("httpx")]


def test_a_bare_json_object_gets_empty_answers_from_llama_cpp(tmp_path: Path) -> None:
    """The fake server's other half: without the schema every answer is ``{}``."""
    with FakeLLMServer.llama_cpp() as server:
        from acl_llm.envs import get_family
        from acl_llm.teachers import build_teacher

        options = {"model": "openai/fake", "api_base": server.url, "answer": "moves"}
        options |= {"response_format": "json_object", "timeout": 30, "repair_attempts": 0}
        teacher = build_teacher(get_family("mountain-car"), "llm", options, seed=0)
        teacher.run_dir = tmp_path
        teacher.initial()
    (decision,) = [
        r
        for r in map(json.loads, (tmp_path / "transcript.jsonl").read_text().splitlines())
        if r["type"] == "decision"
    ]
    assert decision["source"] == "fallback" and "invalid answer" in decision["reason"]


def test_own_teacher_package_registers_by_entry_point(tmp_path: Path) -> None:
    target = tmp_path / "site"
    subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "install",
            "-q",
            "--no-deps",
            "--no-build-isolation",
            "--no-index",
            "--target",
            str(target),
            str(EXAMPLES / "own_teacher"),
        ],
        check=True,
        capture_output=True,
    )
    env = {**os.environ, "PYTHONPATH": str(target)}
    code = (
        "from acl_llm.teachers import TEACHERS, get_teacher; "
        "print(get_teacher('ladder').__module__)"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], env=env, check=True, capture_output=True, text=True
    )
    assert out.stdout.strip() == "ladder_teacher"
    run = tmp_path / "run"
    cmd = [sys.executable, "-m", "acl_llm.runner"]
    cmd += split_argv(
        "compare --preset mountain-car-smoke --teacher ladder --baseline random "
        "--teacher-option step=0.5 --total-steps 1500 --steps-per-env 500 --test-episodes 1 "
        "--quiet"
    )
    cmd += ["--out", str(run)]
    subprocess.run(cmd, env=env, check=True, capture_output=True, cwd=tmp_path)
    summary = json.loads((run / "summary.json").read_text())
    assert summary["model1"]["teacher"] == "ladder"


def test_the_runner_commands_the_examples_give_parse() -> None:
    """A ``runner COMMAND ...`` quoted in an example's docstring is accepted as written
    (``runner compare`` without ``--out`` is not)."""
    import argparse
    import re
    import shlex

    from acl_llm.runner.cli import parser

    ap = parser()
    sub = next(a for a in ap._actions if isinstance(a, argparse._SubParsersAction))
    quoted = [
        (path.name, text)
        for path in sorted(EXAMPLES.rglob("*.py"))
        for text in re.findall(r"`runner ([^`]+)`", path.read_text())
    ]
    commands = [(name, shlex.split(t)) for name, t in quoted if t.split()[0] in sub.choices]
    assert any(argv[0] == "compare" for _, argv in commands)
    for name, argv in commands:
        try:
            ap.parse_args(argv)
        except SystemExit as exc:
            raise AssertionError(f"{name}: runner {shlex.join(argv)} is refused") from exc


def test_the_readme_example_names_the_extra_it_needs() -> None:
    """The own-loop snippet imports Stable-Baselines3: its section names the extra."""
    import re

    readme = (ROOT / "README.md").read_text()
    section = readme.split("## A curriculum in your own loop", 1)[1].split("\n## ", 1)[0]
    (block,) = re.findall(r"```python\n(.*?)```", section, flags=re.S)
    assert "stable_baselines3" in block
    intro = " ".join(section.split("```python", 1)[0].split())
    assert "`[sb3]` extra" in intro and "pip install '.[sb3]'" in intro


def test_the_readme_example_runs(capsys: Any) -> None:
    pytest.importorskip("stable_baselines3")
    import re

    readme = (ROOT / "README.md").read_text()
    (block,) = re.findall(r"```python\n(.*?)```", readme, flags=re.S)
    assert "total_timesteps=20_000" in block
    namespace: dict[str, Any] = {"__name__": "readme_example"}
    exec(compile(block.replace("20_000", "512"), "README.md", "exec"), namespace)
    env, steps = namespace["env"], namespace["model"].num_timesteps  # one rollout at least
    assert sum(c["steps"] for c in env.curriculum) == steps >= 512 and len(env.curriculum) > 1
    assert str(env.curriculum[-1]["params"]) in capsys.readouterr().out


def test_shared_workers_fill_one_curriculum(monkeypatch: pytest.MonkeyPatch, capsys: Any) -> None:
    pytest.importorskip("stable_baselines3")
    namespace = run_example("shared_workers.py", monkeypatch, "1024")
    curriculum, episodes = namespace["curriculum"], namespace["episodes"]
    assert namespace["steps"] == 1024  # one rollout: 256 steps a worker, an episode each
    assert sorted(episodes) == [0, 1, 2, 3] and all(n >= 1 for n in episodes.values())
    for worker, n in episodes.items():  # each ended episode: a proposal for its worker
        assert sum(1 for e in curriculum if e["worker"] == worker) == n
    assert "environments in one curriculum" in capsys.readouterr().out
