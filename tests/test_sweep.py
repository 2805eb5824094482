"""`runner sweep`: the grid and its names, the local pool, failing cells, restarts, and a
Ray cluster on 127.0.0.1 that loses a worker during the sweep."""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
import tomllib
from collections.abc import Iterator
from pathlib import Path

import pytest
from cliargs import split_argv
from pydantic import ValidationError

from acl_llm.runner import cli
from acl_llm.runner.cli import flags as cli_flags
from acl_llm.runner.grid import aggregate, execute, plan, sweep

#: 4 cells (2 teachers x 2 seeds) of the MountainCar smoke preset made smaller still.
GRID = split_argv(
    "--teachers rules,dr --presets mountain-car-smoke --seeds 0-1 --set total_steps=1000 --set "
    "steps_per_env=500 --set n_envs=2 --set dqn.eval_every=500 --set eval_episodes=1 "
    "--set test_envs=2 --set test_episodes=2 --quiet"
)
#: The same grid as a spec file.
SPEC = """
teachers = ["rules", "dr"]
presets = ["mountain-car-smoke"]
seeds = "0-1"

[set]
total_steps = 1000
steps_per_env = 500
n_envs = 2
eval_episodes = 1
test_envs = 2
test_episodes = 2
dqn.eval_every = 500

[executor]
kind = "local"
workers = 1
"""
CELLS = [
    "runs/mountain-car-smoke/dr/seed-0",
    "runs/mountain-car-smoke/dr/seed-1",
    "runs/mountain-car-smoke/rules/seed-0",
    "runs/mountain-car-smoke/rules/seed-1",
]


def read(path: Path) -> dict:
    return json.loads(path.read_text())


def stamps(out: Path) -> dict[str, int]:
    return {cell: (out / cell / "summary.json").stat().st_mtime_ns for cell in CELLS}


def numbers(groups: list[dict]) -> list[dict]:
    """The groups without their wall times (a redone cell takes another time)."""
    return [{k: v for k, v in g.items() if k != "wall_seconds"} for g in groups]


def check_complete(out: Path, result: dict) -> None:
    """Every cell finished, and the aggregate holds each cell's own numbers."""
    assert result["failed"] == [] and result["cells"] == 4
    assert all(aggregate.is_complete(out / cell) for cell in CELLS)
    assert [g["label"] for g in result["groups"]] == [
        "mountain-car-smoke/rules",
        "mountain-car-smoke/dr",
    ]
    for g in result["groups"]:
        assert g["runs"] == [
            f"runs/mountain-car-smoke/{g['teacher']}/seed-0",
            f"runs/mountain-car-smoke/{g['teacher']}/seed-1",
        ]
        for i, run in enumerate(g["runs"]):
            summary = read(out / run / "summary.json")
            assert g["model1"]["mean_return"]["per_seed"][i] == summary["model1"]["mean_return"]
            assert g["config"]["total_steps"] == 1000 and g["config"]["dqn"]["eval_every"] == 500
    # two decision points of 500 steps: the rules keep their first environment (flagged)
    assert "| mountain-car-smoke/rules ⚠ | random order | 2 |" in (out / "study.md").read_text()
    assert (out / "study_returns.png").stat().st_size > 0


def test_local_sweep_two_workers_restart_and_a_failing_cell(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "sweep"
    assert (
        cli.main(["sweep", *GRID, "--executor", "local", "--workers", "2", "--out", str(out)]) == 0
    )
    result = read(out / "study.json")
    assert (result["ran"], result["reused"]) == (4, 0)
    check_complete(out, result)
    assert sorted(read(out / sweep.STATUS)["done"]) == CELLS

    # the same grid from a TOML file: every cell is reused, nothing trains
    spec = tmp_path / "sweep.toml"
    spec.write_text(SPEC)
    before = stamps(out)
    assert cli.main(["sweep", "--spec", str(spec), "--out", str(out), "--quiet"]) == 0
    again = read(out / "study.json")
    assert (again["ran"], again["reused"]) == (0, 4)
    assert again["groups"] == result["groups"] and stamps(out) == before

    # one cell fails: the other pending cell still runs, the failure is listed, exit 1
    for cell in ("runs/mountain-car-smoke/dr/seed-1", "runs/mountain-car-smoke/rules/seed-0"):
        (out / cell / "summary.json").unlink()
    real = execute.run_cells

    def run_cells(cells: list[plan.Cell], **kwargs: int) -> None:
        if any(cell.teacher == "dr" and cell.seed == 1 for cell in cells):
            raise RuntimeError("boom")
        real(cells, **kwargs)

    monkeypatch.setattr(execute, "run_cells", run_cells)
    capsys.readouterr()
    assert cli.main(["sweep", "--spec", str(spec), "--out", str(out), "--quiet"]) == 1
    broken = read(out / "study.json")
    assert (broken["ran"], broken["reused"]) == (1, 2)
    assert [(f["run"], f["error"]) for f in broken["failed"]] == [
        ("runs/mountain-car-smoke/dr/seed-1", "RuntimeError: boom")
    ]
    assert "raise RuntimeError" in broken["failed"][0]["traceback"]
    assert [g["seeds"] for g in broken["groups"]] == [[0, 1], [0]]
    assert (
        "failed: runs/mountain-car-smoke/dr/seed-1: RuntimeError: boom" in capsys.readouterr().out
    )
    assert "1 run(s) failed" in (out / "study.md").read_text()

    # the same command again retries the failed cell only
    monkeypatch.undo()
    assert cli.main(["sweep", "--spec", str(spec), "--out", str(out), "--quiet"]) == 0
    fixed = read(out / "study.json")
    assert (fixed["ran"], fixed["reused"]) == (1, 3)
    assert numbers(fixed["groups"]) == numbers(result["groups"])  # same seeds, same numbers


def test_grid_from_flags_equals_grid_from_spec_and_variations_name_cells(tmp_path: Path) -> None:
    spec = tmp_path / "sweep.toml"
    spec.write_text(SPEC)
    grid, executor = sweep.load_spec(spec)
    assert executor == {"kind": "local", "workers": 1}
    flags = plan.Grid.model_validate(
        {
            "teachers": ["rules", "dr"],
            "presets": ["mountain-car-smoke"],
            "seeds": "0-1",
            "set": cli_flags.options(GRID[7:-1:2], "--set"),
        }
    )
    assert grid == flags
    assert (
        sorted(j.out.relative_to(tmp_path).as_posix() for j in plan.plan(grid, tmp_path)) == CELLS
    )

    varied = plan.Grid.model_validate(
        {
            "teachers": ["rules"],
            "presets": ["smoke", "paper-50k"],
            "seeds": [3],
            "set": {"dqn": {"lr": 0.01}},
            "vary": cli_flags.vary(["steps_per_env=250,500", "dqn.eps_decay=[0.99]"]),
        }
    )
    jobs = plan.plan(varied, tmp_path)
    names = [j.out.relative_to(tmp_path / "runs").as_posix() for j in jobs]
    assert names == [
        f"{preset}/rules/dqn.eps_decay=0.99,steps_per_env={steps}/seed-3"
        for preset in ("smoke", "paper-50k")
        for steps in (250, 500)
    ]
    assert [
        (j.config.steps_per_env, j.config.dqn.eps_decay, j.config.dqn.lr) for j in jobs[:2]
    ] == [(250, 0.99, 0.01), (500, 0.99, 0.01)]
    assert jobs[2].config.total_steps == 1_000_000  # each preset keeps its own values

    with pytest.raises(ValidationError, match="axis of the sweep"):
        plan.Grid.model_validate({"teachers": ["rules"], "set": {"seed": 3}})
    with pytest.raises(ValidationError, match="non-empty list"):
        plan.Grid.model_validate({"teachers": ["rules"], "vary": {"n_envs": []}})
    with pytest.raises(ValidationError, match="no_such_field"):
        plan.plan(
            plan.Grid.model_validate({"teachers": ["rules"], "set": {"no_such_field": 1}}),
            tmp_path,
        )


def test_sweep_refuses_bad_input(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    spec = tmp_path / "sweep.toml"
    spec.write_text(SPEC)
    cases = [
        (["--spec", str(spec), "--teachers", "rules"], "holds the grid: drop --teachers"),
        (["--presets", "smoke"], "needs --teachers"),
        (["--teachers", "nope", "--presets", "smoke"], "unknown teacher 'nope'"),
        (["--teachers", "rules", "--set", "teacher=dr"], "axis of the sweep"),
        (["--teachers", "rules", "--executor", "local", "--workers", "0"], "workers"),
    ]
    for i, (args, message) in enumerate(cases):
        assert cli.main(["sweep", *args, "--out", str(tmp_path / f"o{i}")]) == 2, args
        assert message in capsys.readouterr().err
    # Ray missing: one message naming the extra, and nothing written
    monkeypatch.setitem(sys.modules, "ray", None)
    monkeypatch.delitem(sys.modules, "acl_llm.runner.grid.sweep_ray", raising=False)
    assert cli.main(["sweep", *GRID, "--executor", "ray", "--out", str(tmp_path / "r")]) == 2
    assert "acl-llm[ray]" in capsys.readouterr().err
    assert not any((tmp_path / f"o{i}").exists() for i in range(len(cases)))
    assert not (tmp_path / "r").exists()


# --- Ray -------------------------------------------------------------------------------

#: Keeps Ray on 127.0.0.1, lets a second process join without token setup, no telemetry.
RAY_ENV = {
    "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER": "0",
    "RAY_AUTH_MODE": "disabled",
    "RAY_USAGE_STATS_ENABLED": "0",
}
RAY_CLI = "import sys; from ray.scripts.scripts import main; sys.argv[0] = 'ray'; main()"


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def cmdline(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode()
    except OSError:
        return ""


def kill_group(pgid: int, sig: int) -> None:
    with contextlib.suppress(ProcessLookupError):  # the group has ended already
        os.killpg(pgid, sig)


@pytest.fixture
def ray_head(tmp_path: Path) -> Iterator[tuple[str, dict[str, str], list[int]]]:
    """A 2-CPU Ray head on 127.0.0.1 in its own process group, stopped by that group's id.

    Yields its address, the environment to join it with, and a list the test adds the
    pids of Ray workers it saw to (killed at the end too if still there).
    """
    pytest.importorskip("ray")
    env = {**os.environ, **RAY_ENV}
    port = free_port()
    temp = Path(tempfile.mkdtemp(prefix="ray-"))  # short: Ray's socket paths must fit
    log_path = tmp_path / "ray-head.log"
    workers: list[int] = []
    with log_path.open("w") as log:
        head = subprocess.Popen(
            [
                sys.executable,
                "-c",
                RAY_CLI,
                *split_argv("start --head --node-ip-address 127.0.0.1 --port"),
                str(port),
                *split_argv(
                    "--num-cpus 2 --include-dashboard false --disable-usage-stats --temp-dir"
                ),
                str(temp),
                "--block",
            ],
            env=env,
            stdout=log,
            stderr=subprocess.STDOUT,
            start_new_session=True,
        )
    try:
        deadline = time.monotonic() + 90
        while "Ray runtime started" not in log_path.read_text():
            assert head.poll() is None, f"ray start failed:\n{log_path.read_text()}"
            assert time.monotonic() < deadline, f"ray start timed out:\n{log_path.read_text()}"
            time.sleep(0.2)
        yield f"127.0.0.1:{port}", env, workers
    finally:
        kill_group(head.pid, signal.SIGTERM)
        with contextlib.suppress(subprocess.TimeoutExpired):  # then SIGKILL below
            head.wait(timeout=2)
        kill_group(head.pid, signal.SIGKILL)  # Ray drains for 30 s after SIGTERM
        head.wait()
        for pid in workers:  # workers sit in process groups of their own
            if cmdline(pid).startswith("ray::"):
                os.kill(pid, signal.SIGKILL)
        shutil.rmtree(temp, ignore_errors=True)


def test_ray_sweep_survives_a_killed_worker_and_restarts_without_training(
    ray_head: tuple[str, dict[str, str], list[int]], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    address, env, workers = ray_head
    out = tmp_path / "sweep"
    argv = [
        "sweep",
        *GRID,
        *split_argv("--executor ray --address"),
        address,
        *split_argv("--num-cpus 1 --max-retries 2 --out"),
        str(out),
    ]
    logs = tmp_path / "sweep.log"
    with logs.open("w") as log:
        driver = subprocess.Popen(
            [sys.executable, "-m", "acl_llm.runner", *argv],
            env=env,
            stdout=log,
            stderr=subprocess.STDOUT,
        )
    killed = None
    deadline = time.monotonic() + 150
    try:
        while driver.poll() is None and time.monotonic() < deadline:
            try:
                status = read(out / sweep.STATUS)
            except (OSError, ValueError):
                status = None
            if status:
                workers.extend(a["pid"] for tries in status["attempts"].values() for a in tries)
            if killed is None and status and status["running"]:
                pid = status["attempts"][status["running"][0]][-1]["pid"]
                assert cmdline(pid).startswith("ray::run_cell"), cmdline(pid)
                os.kill(pid, signal.SIGKILL)  # a Ray worker dies in the middle of a cell
                killed = pid
            time.sleep(0.1)
    finally:
        if driver.poll() is None:
            driver.kill()
        driver.wait()
    assert driver.returncode == 0, logs.read_text()
    assert killed is not None, "no cell was seen running"

    result = read(out / "study.json")
    assert (result["ran"], result["reused"]) == (4, 0)
    check_complete(out, result)
    attempts = read(out / sweep.STATUS)["attempts"]
    assert sorted(attempts) == CELLS
    # the killed worker's cell ran again (on another worker)
    assert any(killed in [a["pid"] for a in tries[:-1]] for tries in attempts.values())

    # the same command again: every cell reused, nothing trains (Ray is not even joined)
    before = stamps(out)
    for key, value in RAY_ENV.items():
        monkeypatch.setenv(key, value)
    assert cli.main(argv) == 0
    again = read(out / "study.json")
    assert (again["ran"], again["reused"], again["failed"]) == (0, 4, [])
    assert stamps(out) == before
    assert again["groups"] == result["groups"]


def test_batches_hold_every_teacher_of_a_preset(tmp_path: Path) -> None:
    """The batched executor trains cells of several teachers together (one batch per
    env family and learner config, cut at ``batch`` runs), and each cell comes out as it
    does trained alone: the same curriculum and the same training curve (and, with its
    plots left out, complete without them)."""
    data = tomllib.loads(SPEC)
    data.pop("executor")
    grid = plan.Grid.model_validate(
        {**data, "teachers": ["rules", "alp-gmm"], "presets": ["mountain-car-smoke"]}
    )
    cells = plan.plan(grid, tmp_path / "together")
    pieces = execute.batch_pieces(cells, workers=1, batch=256)
    assert [len(p) for p in pieces] == [4]  # 2 teachers x 2 seeds, one batch
    assert {c.teacher for c in pieces[0]} == {"rules", "alp-gmm"}
    assert [len(p) for p in execute.batch_pieces(cells, workers=2, batch=256)] == [2, 2]
    assert [len(p) for p in execute.batch_pieces(cells, workers=1, batch=3)] == [2, 2]
    execute.run_cells(pieces[0], plots=False)  # as `run_plots = false` in [executor]
    for cell in cells:
        assert json.loads((cell.out / "timing.json").read_text())["runs_in_batch"] == 4
        assert not list(cell.out.glob("*.png")) and aggregate.is_complete(cell.out)
        assert "Plots not drawn" in (cell.out / "report.md").read_text()
    # trained alone: a cell of each teacher, the batch's first row and its last (the
    # other two take the same path with another seed)
    first, last = pieces[0][0], pieces[0][-1]
    assert first.teacher != last.teacher and first.seed != last.seed
    for cell in (first, last):
        alone = tmp_path / "alone" / cell.out.relative_to(tmp_path / "together")
        execute.run_cells([plan.Cell(cell.teacher, cell.seed, cell.config, alone)])
        assert (alone / "test_returns.png").exists()
        for model in ("model1", "model2"):
            for name in ("curriculum.json", "metrics.jsonl"):
                got = (cell.out / model / name).read_text()
                assert got == (alone / model / name).read_text(), (cell.out, model, name)
