"""Workers die with their driver (learners/processes.py), and a grid that meets a cell
another process holds waits for it or says so (runner/grid/run.py): real processes,
real SIGKILLs, each worker checked by its pid."""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from cliargs import split_argv

from acl_llm.runner import cli
from acl_llm.runner.artifacts import lock
from acl_llm.runner.grid import execute, run

ENV = {**os.environ, "SDL_VIDEODRIVER": "dummy", "LITELLM_LOCAL_MODEL_COST_MAP": "True"}
#: A sweep of two cells that would train for many minutes: killed long before it ends.
LONG = (
    "sweep --teachers rules,dr --presets smoke --seeds 0 --quiet --no-run-plots "
    "--set total_steps=2000000 --set steps_per_env=1000000"
)
#: Two tiny cells: seconds each.
TINY = (
    "sweep --teachers rules --presets smoke --seeds 0 --quiet --no-run-plots "
    "--set total_steps=600 --set steps_per_env=300 --set n_envs=2 --set eval_episodes=1 "
    "--set test_envs=1 --set test_episodes=1 --set dqn.learning_starts=100 "
    "--set dqn.eval_every=300"
)


def alive(pid: int) -> bool:
    """True while ``pid`` runs (a zombie waiting for its reaper counts as ended)."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (OSError, IndexError):
        return False
    return state not in ("Z", "X")


def gone_within(pids: list[int], seconds: float) -> bool:
    deadline = time.monotonic() + seconds
    while any(alive(p) for p in pids):
        if time.monotonic() > deadline:
            return False
        time.sleep(0.1)
    return True


def end(pids: list[int]) -> None:
    """SIGKILL what the test started and is still there (a failed test's leftovers)."""
    for pid in pids:
        if alive(pid):
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, signal.SIGKILL)


def cell_holders(out: Path, driver: int, cells: int, seconds: float) -> dict[Path, int]:
    """Wait until ``cells`` cell directories of ``out`` are each locked by a process other
    than ``driver`` (a pool worker writes its own pid into the lock it takes)."""
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        held = lock.held_elsewhere(p.parent for p in out.glob("runs/*/*/seed-*/.lock"))
        pids = {path: int(pid) for path, pid in held.items() if pid.isdigit()}
        if len(pids) == cells and driver not in pids.values():
            return pids
        time.sleep(0.2)
    raise AssertionError(f"the workers never took their cells' locks within {seconds} s")


@pytest.mark.slow
@pytest.mark.parametrize("executor", ["local", "batched"])
def test_sigkill_of_the_driver_ends_its_two_workers(tmp_path: Path, executor: str) -> None:
    """A sweep on 2 workers, its driver SIGKILLed while both cells train: both workers end
    within seconds (they went on training, holding the cells' locks, for 10 minutes)."""
    out = tmp_path / "sweep"
    args = [*split_argv(LONG), "--executor", executor, "--workers", "2", "--out", str(out)]
    driver = subprocess.Popen(
        [sys.executable, "-m", "acl_llm.runner", *args],
        env=ENV,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    workers: list[int] = []
    try:
        holders = cell_holders(out, driver.pid, cells=2, seconds=240)
        workers = sorted(set(holders.values()))
        assert len(workers) == 2 and all(alive(p) for p in workers)
        driver.send_signal(signal.SIGKILL)
        driver.wait()
        assert gone_within(workers, 10), f"workers {workers} outlived their driver"
        # the cells are free for a rerun: within the 10 s a rerun waits for them (a
        # worker's forked children, which share its lock, end a moment after it)
        deadline = time.monotonic() + 10
        while lock.held_elsewhere(holders) and time.monotonic() < deadline:
            time.sleep(0.2)
        assert lock.held_elsewhere(holders) == {}
    finally:
        if driver.poll() is None:
            driver.kill()
            driver.wait()
        end(workers)


CHILD = """
import os, subprocess, sys, time
grandchild = subprocess.Popen([sys.executable, "-c", {code!r}, str(os.getpid())])
print(grandchild.pid, flush=True)
time.sleep(600)
"""
GRANDCHILD = """
import sys, time
from acl_llm.learners import processes
if {fallback!r}:
    processes._death_signal = lambda: False
how = processes.die_with_parent(int(sys.argv[1]))
print(how, flush=True)
time.sleep(600)
"""


@pytest.mark.parametrize("fallback", [False, True])
def test_a_process_that_dies_with_its_parent_ends_on_its_sigkill(fallback: bool) -> None:
    """`die_with_parent` by Linux's parent-death signal and by the watching thread (where
    prctl is missing): the parent SIGKILLed, the child ends within seconds."""
    code = CHILD.format(code=GRANDCHILD.format(fallback=fallback))
    parent = subprocess.Popen(
        [sys.executable, "-c", code], env=ENV, stdout=subprocess.PIPE, text=True
    )
    child = 0
    try:
        assert parent.stdout is not None
        child = int(parent.stdout.readline())
        deadline = time.monotonic() + 60
        while not Path(f"/proc/{child}/cmdline").exists() and time.monotonic() < deadline:
            time.sleep(0.05)
        time.sleep(3)  # the child has imported the module and set its watch by now
        assert alive(child)
        parent.send_signal(signal.SIGKILL)
        parent.wait()
        assert gone_within([child], 10), "the child outlived its parent"
    finally:
        if parent.poll() is None:
            parent.kill()
            parent.wait()
        end([child] if child else [])


HOLDER = """
import sys, time
from pathlib import Path
from acl_llm.runner.artifacts import lock
lock.acquire(Path(sys.argv[1]))
print("held", flush=True)
time.sleep(float(sys.argv[2]))
"""


def hold(cell: Path, seconds: float) -> subprocess.Popen[str]:
    """Another process holding ``cell``'s lock for ``seconds`` (as a live orphan would)."""
    holder = subprocess.Popen(
        [sys.executable, "-c", HOLDER, str(cell), str(seconds)],
        env=ENV,
        stdout=subprocess.PIPE,
        text=True,
    )
    assert holder.stdout is not None and holder.stdout.readline().strip() == "held"
    return holder


def broken_first_run(out: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """The sweep run once with its one cell failing (as a killed run leaves it: a marker
    and an unfinished cell); returns the cell's directory."""

    def broken(*args: object, **kwargs: object) -> None:
        raise RuntimeError("killed")

    with monkeypatch.context() as patch:
        patch.setattr(execute, "compare_many", broken)
        assert cli.main([*split_argv(TINY), "--out", str(out)]) == 1
    return out / "runs" / "smoke" / "rules" / "seed-0"


def test_a_rerun_waits_for_a_cell_held_a_moment_longer(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture
) -> None:
    """A cell held by another process that ends 2 s later: the rerun waits, says so, then
    runs the cell (it failed it with RunLocked)."""
    out = tmp_path / "sweep"
    cell = broken_first_run(out, monkeypatch)
    holder = hold(cell, 2)
    try:
        assert cli.main([*split_argv(TINY), "--out", str(out)]) == 0
    finally:
        holder.wait()
    assert f"held by other processes (pids {holder.pid})" in caplog.text
    assert (cell / "summary.json").is_file()


def test_a_rerun_meeting_a_cell_still_held_names_it_and_runs_nothing(
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    """A cell still held after the wait: exit 1, one line naming the cell and the holder's
    pid, before any cell runs (every cell failed with RunLocked, then the table hung)."""
    out = tmp_path / "sweep"
    cell = broken_first_run(out, monkeypatch)
    status = (out / execute.STATUS).read_text()
    monkeypatch.setattr(run, "HOLDER_WAIT", 1.0)
    holder = hold(cell, 600)
    try:
        capsys.readouterr()
        assert cli.main([*split_argv(TINY), "--out", str(out)]) == 1
        err = capsys.readouterr().err
    finally:
        holder.kill()
        holder.wait()
    assert f"runs/smoke/rules/seed-0 (pid {holder.pid})" in err
    assert "still held by other processes after 1 s" in err
    assert (out / execute.STATUS).read_text() == status  # no cell ran, none failed anew
