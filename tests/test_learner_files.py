"""Learner files from elsewhere: never unpickled, and a damaged one is named (issue 22).

An SB3 run's ``model.pt`` and a checkpoint's ``learner.pt`` hold tensors and plain data
only; one carrying an object that would run code when unpickled, or one that is
truncated or garbled, is refused with exit 2 and a message naming the file.
"""

from __future__ import annotations

import hashlib
import json
import shutil
from pathlib import Path

import pytest
import torch
from cliargs import split_argv

from acl_llm.learners import serial
from acl_llm.runner import cli
from acl_llm.runner.cli import main

pytest.importorskip("stable_baselines3")

ARGS = split_argv(
    "compare --preset smoke --learner sb3-dqn --teacher rules --quiet --steps-per-env 400 "
    "--total-steps 800 --checkpoint-every 400 --test-envs 1 --test-episodes 1 "
    "--eval-every 400 --eval-episodes 1"
)


class Evil:
    """Unpickling this creates ``marker``: a foreign file running code."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self):
        return (Path.touch, (self.marker,))


def poisoned(path: Path, marker: Path) -> Path:
    """``path``'s learner state with one extra key whose object would touch ``marker``
    (read back in full: this test's own file, whatever format the learner wrote)."""
    state = torch.load(path, weights_only=False)
    torch.save({**state, "extra": Evil(marker)}, path)
    return path


def damage(path: Path, how: str) -> Path:
    data = path.read_bytes()
    if how == "truncated":
        path.write_bytes(data[: len(data) // 2])
    elif how == "garbled":  # 64 bytes of tensor data changed, the length kept
        at = len(data) * 3 // 4
        path.write_bytes(data[:at] + bytes(b ^ 0xFF for b in data[at : at + 64]) + data[at + 64 :])
    elif how == "empty":
        path.write_bytes(b"")
    else:
        path.write_text('{"not": "a torch file"}')
    return resealed(path)


#: What the message says for each kind of damage.
SAYS = {
    "truncated": "truncated or damaged: its zip archive is broken",
    "garbled": "fails its CRC check",
    "empty": "it is empty",
    "text": "not a torch file",
}


@pytest.fixture(scope="module")
def stopped(tmp_path_factory):
    """A sb3-dqn run stopped at its first checkpoint (Model 1, step 400)."""
    out = tmp_path_factory.mktemp("sb3") / "run"
    calls = {"n": 0}
    original = cli.compare.GracefulStop

    class StopSoon(original):
        def requested(self) -> bool:
            calls["n"] += 1
            return calls["n"] == 2

    mp = pytest.MonkeyPatch()
    mp.setattr(cli.compare, "GracefulStop", StopSoon)
    try:
        assert main([*ARGS, "--out", str(out)]) == 130
    finally:
        mp.undo()
    return out


@pytest.fixture(scope="module")
def finished(stopped, tmp_path_factory):
    out = tmp_path_factory.mktemp("sb3") / "done"
    shutil.copytree(stopped, out)
    assert main(["resume", str(out), "--quiet"]) == 0
    return out


def checkpoint_file(run: Path) -> Path:
    """The learner file of model 1's latest checkpoint (the one a resume loads)."""
    folder = run / "model1" / "checkpoint"
    return folder / json.loads((folder / "latest.json").read_text())["checkpoint"] / "learner.pt"


def resealed(path: Path) -> Path:
    """``path`` with its sha256 forged into the record beside it (a checkpoint's
    manifest.json, a model's done.json), so the file gets past the run's integrity
    check and reaches the loader, as one made by someone who also rewrote the record."""
    for record in (path.parent / "manifest.json", path.parent / "done.json"):
        data = json.loads(record.read_text()) if record.exists() else {}
        if path.name in data.get("files", {}):
            data["files"][path.name] = hashlib.sha256(path.read_bytes()).hexdigest()
            record.write_text(json.dumps(data))
            _reseal_run(path)
            _reseal_run(record)
            return path
    raise AssertionError(f"no record of {path}")


def _reseal_run(changed: Path) -> None:
    """The run's own manifest.json (two folders up, when there is one) forged to match
    ``changed`` too: `runner evaluate` checks a model's done.json against it."""
    for run in (changed.parent.parent, changed.parent.parent.parent):
        manifest = run / "manifest.json"
        if not manifest.exists():
            continue
        data = json.loads(manifest.read_text())
        name = changed.relative_to(run).as_posix()
        if name in data.get("files", {}):
            data["files"][name] = hashlib.sha256(changed.read_bytes()).hexdigest()
            manifest.write_text(json.dumps(data))
            return


def test_a_poisoned_checkpoint_is_refused_on_resume_and_runs_nothing(stopped, tmp_path, capsys):
    run = tmp_path / "run"
    shutil.copytree(stopped, run)
    target, marker = checkpoint_file(run), tmp_path / "ran-code"
    resealed(poisoned(target, marker))
    capsys.readouterr()
    assert main(["resume", str(run), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert f"{target}: refused to load" in err and "getattr" in err, err
    assert not marker.exists()


def test_a_poisoned_model_is_refused_by_evaluate_and_runs_nothing(finished, tmp_path, capsys):
    run = tmp_path / "run"
    shutil.copytree(finished, run)
    target, marker = run / "model2" / "model.pt", tmp_path / "ran-code"
    resealed(poisoned(target, marker))
    capsys.readouterr()
    assert main(["evaluate", str(run), "--out", str(tmp_path / "eval"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert f"{target}: refused to load" in err, err
    assert not marker.exists()
    with pytest.raises(serial.UnsafeFile):
        serial.load(target)
    assert not marker.exists()


@pytest.mark.parametrize("how", list(SAYS))
def test_a_damaged_checkpoint_or_model_names_the_file_and_exits_2(
    stopped, finished, tmp_path, capsys, how
):
    run = tmp_path / "stopped"
    shutil.copytree(stopped, run)
    target = checkpoint_file(run)
    damage(target, how)
    capsys.readouterr()
    assert main(["resume", str(run), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert f"{target}: damaged learner file: " in err and SAYS[how] in err, err
    assert err.count("\n") == 1 and "miniz" not in err and "Errno" not in err, err
    done = tmp_path / "finished"
    shutil.copytree(finished, done)
    damage(done / "model1" / "model.pt", how)
    assert main(["evaluate", str(done), "--out", str(tmp_path / "eval"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert f"{done / 'model1' / 'model.pt'}: damaged learner file: " in err, err
    assert SAYS[how] in err and "miniz" not in err and "Errno" not in err, err


def test_a_learner_file_of_another_learner_is_refused_naming_it(finished, tmp_path, capsys):
    from acl_llm.envs import get_family
    from acl_llm.learners import DoubleDQN, DQNConfig

    family = get_family("lunar-lander")
    run = tmp_path / "run"
    shutil.copytree(finished, run)
    learner = DoubleDQN.for_env(family.make(family.default(), 0), DQNConfig())
    learner.save(run / "model1" / "model.pt")  # valid tensors, not an sb3-dqn state
    resealed(run / "model1" / "model.pt")
    capsys.readouterr()
    assert main(["evaluate", str(run), "--out", str(tmp_path / "eval"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert f"{run / 'model1' / 'model.pt'}: not a saved state of this SB3DQN learner" in err, err
