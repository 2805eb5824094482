"""SIGTERM (a batch scheduler, ``timeout``, Docker) stops a run as the first Ctrl-C does:
at the next safe point, with a checkpoint and the way to go on, exit 143; a second
signal aborts at once. A stopped study continues with the same command."""

from __future__ import annotations

import json
import logging
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

from cliargs import split_argv

from acl_llm.runner.cli import main

ARGS = split_argv(
    "--preset smoke --teacher rules --quiet --steps-per-env 1000 --total-steps 3000 "
    "--checkpoint-every 500 --test-envs 1 --test-episodes 2"
)
STUDY = split_argv(
    "study --preset smoke --total-steps 4000 --steps-per-env 1000 --n-envs 4 --eval-every 500 "
    "--eval-episodes 1 --test-envs 2 --test-episodes 2 --quiet --teachers rules --seeds 0-1"
)


def start(argv: list[str]) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [sys.executable, "-m", "acl_llm.runner", *argv],
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )


def when_training(proc: subprocess.Popen[str], metrics: Path) -> None:
    """Wait until ``metrics`` holds a row: training has begun."""
    deadline = time.monotonic() + 120
    while proc.poll() is None and time.monotonic() < deadline:
        if metrics.exists() and metrics.read_text().strip():
            return
        time.sleep(0.05)
    raise AssertionError(f"no training seen (exit {proc.poll()})")


def test_sigterm_stops_compare_at_a_safe_point_then_resume_finishes(tmp_path, capsys):
    out = tmp_path / "run"
    proc = start(["compare", *ARGS, "--out", str(out)])
    when_training(proc, out / "model1" / "metrics.jsonl")
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 143, err
    assert "SIGTERM: stopping at the next safe point" in err
    assert f"checkpoint written. Continue with: runner resume {out}" in err, err
    pointer = json.loads((out / "model1" / "checkpoint" / "latest.json").read_text())
    assert 0 < pointer["step"] < 3000 and not (out / "summary.json").exists()

    # truncated checkpoints are named (reproduction 9), not miniz's text: every one kept,
    # so that no older checkpoint can stand in for the newest
    damaged = Path(shutil.copytree(out, tmp_path / "damaged"))
    learners = sorted((damaged / "model1" / "checkpoint").glob("ckpt-*/learner.pt"))
    for learner in learners:
        learner.write_bytes(learner.read_bytes()[:1000])
    capsys.readouterr()
    assert main(["resume", str(damaged), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert any(str(learner) in err for learner in learners), err
    assert "miniz" not in err and "Errno" not in err, err

    assert main(["resume", str(out), "--quiet"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert {"model1", "model2", "delta_mean_return"} <= summary.keys()


def signal_when_training(metrics: Path, times: int = 1, gap: float = 0.3) -> threading.Thread:
    """Send this process SIGTERM ``times`` (``gap`` seconds apart) once ``metrics`` holds
    a row."""

    def watch() -> None:
        deadline = time.monotonic() + 120
        while not (metrics.exists() and metrics.read_text().strip()):
            if time.monotonic() > deadline:
                return
            time.sleep(0.05)
        for _ in range(times):
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(gap)

    thread = threading.Thread(target=watch, daemon=True)
    thread.start()
    return thread


def test_a_second_sigterm_aborts_at_once(tmp_path, capsys):
    out = tmp_path / "run"
    # the second signal comes well before the next safe point (a checkpoint every 2000
    # steps), however fast the machine trains
    signal_when_training(out / "model1" / "metrics.jsonl", times=2, gap=0.02)
    argv = [*ARGS[: ARGS.index("--checkpoint-every") + 1], "2000"]
    argv += ARGS[ARGS.index("--checkpoint-every") + 2 :]
    assert main(["compare", *argv, "--out", str(out)]) == 143
    err = capsys.readouterr().err
    assert "stopping at the next safe point" in err and "interrupted (SIGTERM)" in err, err
    assert "Continue with" not in err
    assert signal.getsignal(signal.SIGTERM) == signal.SIG_DFL  # the handlers are undone


def test_sigterm_stops_a_study_and_the_same_command_continues_it(tmp_path, capsys, caplog):
    out = tmp_path / "study"
    argv = [*STUDY, "--out", str(out)]
    signal_when_training(out / "runs" / "rules" / "seed-0" / "model1" / "metrics.jsonl")
    assert main(argv) == 143
    err = capsys.readouterr().err
    assert "checkpointed: run the same command again to continue" in err, err
    for seed in (0, 1):  # the seeds trained together: each stopped with its checkpoint
        cell = out / "runs" / "rules" / f"seed-{seed}"
        assert (cell / "model1" / "checkpoint" / "latest.json").exists(), seed
        assert not (cell / "summary.json").exists()
    caplog.set_level(logging.INFO, logger="acl_llm")
    assert main(argv) == 0
    assert "ran 2, reused 0" in capsys.readouterr().out
    assert caplog.text.count("model1: resuming from ckpt-") == 2, caplog.text
    assert len(json.loads((out / "study.json").read_text())["groups"][0]["seeds"]) == 2


def test_sigterm_stops_a_benchmark_and_its_workers(tmp_path, capsys):
    """``runner benchmark`` stops as ``runner sweep`` does: its pool's running workers
    checkpoint, a piece not started is dropped, and the workers are joined before the
    command exits 143 (before, the command died at once and left them training)."""
    spec = tmp_path / "bench.toml"
    spec.write_text(  # 3 pieces of one run for 2 workers: one waits when the stop comes
        'teachers = ["rules"]\npresets = ["smoke"]\nseeds = "0-2"\n'
        "[set]\ntotal_steps = 4000\nsteps_per_env = 1000\nn_envs = 4\neval_episodes = 1\n"
        "test_envs = 2\ntest_episodes = 2\ndqn.eval_every = 500\n"
        '[executor]\nkind = "batched"\nworkers = 2\nbatch = 1\n'
    )
    import multiprocessing

    out = tmp_path / "bench"
    before = set(multiprocessing.active_children())  # other tests' children, if any
    signal_when_training(out / "runs" / "smoke" / "rules" / "seed-0" / "model1" / "metrics.jsonl")
    assert main(["benchmark", "--spec", str(spec), "--out", str(out), "--quiet"]) == 143
    assert "run the same command again to continue" in capsys.readouterr().err
    assert set(multiprocessing.active_children()) <= before  # the pool's workers joined
    for seed in (0, 1):
        assert (
            out / "runs" / "smoke" / "rules" / f"seed-{seed}" / "model1" / "checkpoint"
        ).exists()
