"""A run directory is owned by one process: a second one is refused and writes nothing;
a finished run is not resumed; an unfinished one is not evaluated."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import pytest
from cliargs import split_argv
from wall_time import contents

from acl_llm.runner.artifacts import lock
from acl_llm.runner.cli import main

#: A smoke run at a third of the preset's steps (its 3 environments of 500).
SMOKE = split_argv(
    "--preset smoke --quiet --test-envs 2 --test-episodes 2 --total-steps 1500 --steps-per-env 500"
)
HOLD = (
    "import sys, time\nfrom acl_llm.runner.artifacts import lock\nlock.acquire(sys.argv[1])\n"
    "print('held', flush=True)\ntime.sleep(600)\n"
)


def snapshot(folder: Path) -> dict[str, tuple[int, bytes]]:
    return {
        str(p.relative_to(folder)): (p.stat().st_mtime_ns, p.read_bytes())
        for p in sorted(folder.rglob("*"))
        if p.is_file()
    }


@pytest.fixture
def held():
    """Hold a directory from another process; yields (hold(dir) -> pid)."""
    procs: list[subprocess.Popen] = []

    def hold(folder: Path) -> int:
        proc = subprocess.Popen(
            [sys.executable, "-c", HOLD, str(folder)], stdout=subprocess.PIPE, text=True
        )
        assert proc.stdout is not None and proc.stdout.readline().strip() == "held"
        procs.append(proc)
        return proc.pid

    yield hold
    for proc in procs:
        proc.kill()
        proc.wait()


@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    out = tmp_path_factory.mktemp("finished") / "run"
    assert main(["compare", *SMOKE, "--out", str(out)]) == 0
    return out


def unfinished_copy(finished: Path, to: Path) -> Path:
    shutil.copytree(finished, to)
    for name in ("summary.json", "model2/done.json", "model2/eval.json"):
        (to / name).unlink()
    return to


@pytest.mark.parametrize(
    "command", ["compare", "seeds", "train", "resume", "evaluate", "study", "sweep"]
)
def test_a_second_process_is_refused_and_writes_nothing(finished, tmp_path, held, capsys, command):
    run = (
        unfinished_copy(finished, tmp_path / "run")
        if command == "resume"
        else finished
        if command == "evaluate"
        else tmp_path / "run"
    )
    run.mkdir(exist_ok=True)
    pid = held(run)
    before = snapshot(run)
    argv = {
        "compare": ["compare", *SMOKE, "--out", str(run), "--force"],
        "seeds": ["compare", *SMOKE, "--seeds", "0-1", "--workers", "1", "--out", str(run)],
        "train": ["train", *SMOKE, "--out", str(run), "--force"],
        "resume": ["resume", str(run), "--quiet"],
        "evaluate": ["evaluate", str(run), "--quiet"],
        "study": ["study", *SMOKE, "--teachers", "rules", "--seeds", "0", "--out", str(run)],
        "sweep": [
            *split_argv("sweep --teachers rules --presets smoke --seeds 0 --quiet --out"),
            str(run),
        ],
    }[command]
    assert main(argv) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and str(run) in err and f"pid {pid}" in err, err
    assert snapshot(run) == before


def test_two_compares_at_once_one_wins_and_the_run_is_whole(finished, tmp_path):
    out = tmp_path / "run"
    out.mkdir()
    cmd = [sys.executable, "-m", "acl_llm.runner", "compare", *SMOKE, "--force", "--out", str(out)]
    procs = [
        subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        for _ in range(2)
    ]
    codes = sorted(p.wait() for p in procs)
    errors = [p.stderr.read() for p in procs]  # type: ignore[union-attr]
    assert codes == [0, 1], errors
    assert any("is in use by another runner process (pid" in e for e in errors), errors
    for name in ("summary.json", "config.json", "model1/metrics.jsonl", "model2/metrics.jsonl"):
        assert contents(out / name) == contents(finished / name), name


def test_a_killed_holder_blocks_no_one(tmp_path, held):
    run = tmp_path / "run"
    pid = held(run)
    os.kill(pid, signal.SIGKILL)
    os.waitpid(pid, 0)
    with lock.hold(run):
        assert lock.holder(run) == str(os.getpid())
    lock.check_free(run)


def test_resume_of_a_finished_run_says_so_and_changes_nothing(finished, tmp_path, capsys):
    run = tmp_path / "run"
    shutil.copytree(finished, run)
    before = snapshot(run)
    assert main(["resume", str(run), "--quiet"]) == 0
    assert "is finished" in capsys.readouterr().out
    assert snapshot(run) == before


def test_evaluate_of_an_unfinished_run_suggests_resume(finished, tmp_path, capsys):
    run = unfinished_copy(finished, tmp_path / "half done")
    before = snapshot(run)
    assert main(["evaluate", str(run), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "is not finished" in err and f"runner resume '{run}'" in err, err
    assert snapshot(run) == before


def test_the_lock_nests_in_one_process(tmp_path):
    with lock.hold(tmp_path), lock.hold(tmp_path):
        assert json.loads((tmp_path / lock.LOCKFILE).read_text()) == os.getpid()
    lock.check_free(tmp_path)
