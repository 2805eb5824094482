"""Checkpoints that let a run continue exactly where it stopped.

A checkpoint is a folder ``ckpt-<step>/`` inside the model's ``checkpoint/`` folder,
written completely before the pointer file ``checkpoint/latest.json`` is replaced
(atomically) to name it. A kill at any moment leaves the pointer naming the last
complete checkpoint. Older folders are removed after the pointer moves.

Environments cannot be pickled (Box2D), so `RecordingEnv` keeps what rebuilds one
exactly: its seed, the state of its generator at the last reset, and the actions taken
since. Rebuilding replays those actions on a fresh environment.
"""

from __future__ import annotations

import errno
import json
import os
import shlex
import shutil
from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym

from acl_llm.learners import serial
from acl_llm.runner.artifacts.rundir import write_json

POINTER = "latest.json"


class RecordingEnv(gym.Wrapper):
    """Records the generator state at every reset and the actions since, for `rebuild`."""

    def __init__(self, env: gym.Env, seed: int) -> None:
        super().__init__(env)
        self.seed = seed
        self._reset_state: dict[str, Any] | None = None  # None: the seeded first reset
        self._actions: list[int] = []

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        if seed is not None:
            raise ValueError("RecordingEnv is seeded once, when it is built")
        self._reset_state = generator_state(self.env)
        self._actions = []
        return self.env.reset(options=options)

    def step(self, action: Any):
        self._actions.append(int(action))
        return self.env.step(action)

    def snapshot(self) -> dict[str, Any]:
        return {"seed": self.seed, "reset_state": self._reset_state, "actions": list(self._actions)}

    @classmethod
    def rebuild(cls, make: Callable[[int], gym.Env], snapshot: dict[str, Any]) -> RecordingEnv:
        """A new env in the state ``snapshot`` described (``make(seed)`` builds and seeds)."""
        env = cls(make(snapshot["seed"]), snapshot["seed"])
        if snapshot["reset_state"] is not None:
            env.reset()  # records this reset; then rewind the generator to the recorded state
            set_generator_state(env.env, snapshot["reset_state"])
            env.env.reset()
            env._reset_state = snapshot["reset_state"]
        for action in snapshot["actions"]:
            env.step(action)
        return env


def generator_state(env: gym.Env) -> dict[str, Any]:
    return dict(env.unwrapped.np_random.bit_generator.state)


def set_generator_state(env: gym.Env, state: dict[str, Any]) -> None:
    env.unwrapped.np_random.bit_generator.state = state


class CheckpointWriteError(RuntimeError):
    """A checkpoint could not be written; its partial files are gone, the last good
    checkpoint is kept."""

    def __init__(
        self, folder: Path, tmp: Path, exc: BaseException, resume_dir: Path | None
    ) -> None:
        if getattr(exc, "errno", None) == errno.ENOSPC or _full(folder):
            cause = "no space left on device"
        else:
            cause = " ".join(str(exc).split()) or type(exc).__name__
        kept = "there is no earlier checkpoint"
        if latest(folder) is not None:
            step = json.loads((folder / POINTER).read_text())["step"]
            kept = f"the last good checkpoint (step {step}) is kept"
        then = (
            f"; then continue with: runner resume {shlex.quote(str(resume_dir))}"
            if resume_dir is not None
            else ""
        )
        super().__init__(
            f"checkpoint {tmp} could not be written: {cause}; it was removed and "
            f"{kept}. Free some space{then}"
        )


def _full(folder: Path) -> bool:
    try:
        return shutil.disk_usage(folder).free < 1 << 20
    except OSError:
        return False


def save(
    folder: Path,
    step: int,
    run_state: dict[str, Any],
    write_learner: Callable[[Path], None],
    resume_dir: Path | None = None,
) -> Path:
    """Write a complete checkpoint for ``step`` and point ``latest.json`` at it; on
    failure remove what was written and raise `CheckpointWriteError` (``resume_dir``:
    the run directory its message tells to resume)."""
    name = f"ckpt-{step:012d}"
    target = folder / name
    tmp = folder / f".{name}.tmp"
    try:
        folder.mkdir(parents=True, exist_ok=True)
        shutil.rmtree(tmp, ignore_errors=True)
        tmp.mkdir()
        write_learner(tmp / "learner.pt")
        serial.save(run_state, tmp / "run.pt")
        _fsync_dir(tmp)
        shutil.rmtree(target, ignore_errors=True)
        os.replace(tmp, target)
        write_json(folder / POINTER, {"checkpoint": name, "step": step})
    except (OSError, RuntimeError) as exc:  # torch reports a full disk as a RuntimeError
        shutil.rmtree(tmp, ignore_errors=True)
        if latest(folder) != target:
            shutil.rmtree(target, ignore_errors=True)
        raise CheckpointWriteError(folder, tmp, exc, resume_dir) from exc
    for old in folder.glob("ckpt-*"):
        if old.name != name:
            shutil.rmtree(old, ignore_errors=True)
    return target


def latest(folder: Path) -> Path | None:
    """The folder of the last complete checkpoint, or None."""
    pointer = folder / POINTER
    if not pointer.exists():
        return None
    target = folder / json.loads(pointer.read_text())["checkpoint"]
    return target if (target / "run.pt").exists() else None


def load_run_state(target: Path) -> dict[str, Any]:
    return serial.to_numpy(serial.load(target / "run.pt"))


def _fsync_dir(path: Path) -> None:
    for item in path.iterdir():
        with item.open("rb") as fh:
            os.fsync(fh.fileno())
