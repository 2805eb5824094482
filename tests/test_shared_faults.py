"""`SharedCurriculum` under faults, with real processes: a worker killed (SIGKILL) and one
hung (SIGSTOP) mid-episode, a teacher that raises, and the Ray backend on 127.0.0.1."""

from __future__ import annotations

import os
import signal
import time
from dataclasses import dataclass
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
import pytest
from shared_checks import FORK, check_one_curriculum, shared_threads, step_async

from acl_llm.envs import EnvParams, get_family
from acl_llm.teachers import Feedback, SharedCurriculum, Teacher, TeacherError


def play_worker(
    factory: Any, steps: int, seed: int, log: Any, pause_at: int = 0, go: Any = None
) -> None:
    """A worker process: random actions; each ended episode's entry and length to ``log``
    (a pipe of its own: a queue's shared lock could die with a killed worker), and that of
    the episode it closes in. It waits for ``go`` before its first step, or sleeps in the
    middle of an episode at step ``pause_at``."""
    env = factory()
    if go is not None:
        go.recv()
    rng = np.random.default_rng(seed)
    _, info = env.reset(seed=seed)
    index, length = info["env_index"], 0
    for t in range(1, steps + 1):
        _, _, term, trunc, _ = env.step(int(rng.integers(3)))
        length += 1
        if term or trunc:
            log.send(("ended", index, length))
            _, info = env.reset()
            index, length = info["env_index"], 0
        if t == pause_at:
            log.send(("paused", index, length))
            time.sleep(120)
    log.send(("closed", index, length))
    env.close()


def test_a_killed_and_a_hung_worker_do_not_stop_the_others() -> None:
    shared = SharedCurriculum("mountain-car", "alp-gmm", seed=4)
    logs = [FORK.Pipe(duplex=False) for _ in range(4)]
    gos = [FORK.Pipe(duplex=False) for _ in range(4)]
    procs = [
        FORK.Process(
            target=play_worker,
            args=(shared.env_fn(i), 1_500, i, logs[i][1]),
            kwargs={"pause_at": 500} if i in (1, 2) else {"go": gos[i][0]},
        )
        for i in range(4)
    ]
    for p in procs:
        p.start()
    records: dict[int, list[tuple[str, int, int]]] = {i: [] for i in range(4)}

    def read_until(i: int, kind: str) -> None:
        while not records[i] or records[i][-1][0] != kind:
            assert logs[i][0].poll(60), f"worker {i} stopped"
            records[i].append(logs[i][0].recv())

    try:
        for i in (1, 2):
            read_until(i, "paused")  # 100 steps into its third episode
        os.kill(procs[1].pid, signal.SIGSTOP)  # hangs, mid-episode
        os.kill(procs[2].pid, signal.SIGKILL)  # dies, mid-episode
        for i in (0, 3):  # the others play their 1,500 steps after that
            gos[i][1].send("go")
            read_until(i, "closed")
            procs[i].join(timeout=30)
            assert procs[i].exitcode == 0
        deadline = time.monotonic() + 10
        while shared.workers != [1]:  # the killed one is dropped, the hung one waits
            assert time.monotonic() < deadline, shared.workers
            time.sleep(0.05)
        assert shared.episodes == {0: 7, 1: 2, 2: 2, 3: 7}
        state = shared.state_dict()
        played: dict[int, int] = {}
        for kind, index, length in (r for rs in records.values() for r in rs):
            if kind != "paused":
                played[index] = played.get(index, 0) + length
        # every step in the curriculum is one of an ended episode (or one closed by its
        # worker): none of the killed worker's half episode
        entries = state["core"]["curriculum"]
        assert {k: e["steps"] for k, e in enumerate(entries) if e["steps"]} == played
        killed = [k for k, owner in enumerate(state["owner"]) if owner == 2]
        assert state["dropped"] == [killed[-1]] == [records[2][-1][1]]  # it was playing it
        assert all(e["worker"] != 2 or e["steps"] > 0 for e in shared.curriculum)
    finally:
        os.kill(procs[1].pid, signal.SIGKILL)
        for p in procs:
            p.join(timeout=10)
        shared.close()


@dataclass
class Failing(Teacher):
    """An episode teacher that raises at its third decision."""

    decides: ClassVar = "episode"
    calls: int = 0

    def initial(self) -> EnvParams:
        return self.family.params(self.family.default_params)

    def next(self, feedback: Feedback) -> EnvParams:
        self.calls += 1
        if self.calls == 3:
            raise TeacherError("out of ideas at the third episode")
        return feedback.params


@pytest.mark.filterwarnings("ignore::UserWarning:gymnasium.vector.async_vector_env")
def test_a_teacher_that_raises_ends_the_loop_with_its_message() -> None:
    family = get_family("mountain-car")
    shared = SharedCurriculum(family, Failing(family), seed=0)
    envs = gym.vector.AsyncVectorEnv([shared.env_fn(i) for i in range(2)])
    start = time.monotonic()
    with pytest.raises(Exception, match="out of ideas at the third episode"):
        step_async(envs, 5_000)
    assert time.monotonic() - start < 10
    envs.close(terminate=True)
    with pytest.raises(TeacherError, match="out of ideas"):
        _ = shared.curriculum
    shared.close()
    assert not shared_threads()


#: Keeps Ray on 127.0.0.1, without token setup or telemetry (as tests/test_sweep.py).
RAY_ENV = {
    "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER": "0",
    "RAY_AUTH_MODE": "disabled",
    "RAY_USAGE_STATS_ENABLED": "0",
}


def ray_worker(factory: Any, steps: int, seed: int) -> list[int]:
    """A Ray task: random actions on worker ``factory.worker``'s env; its episode lengths."""
    env = factory()
    rng = np.random.default_rng(seed)
    env.reset(seed=seed)
    lengths, length = [], 0
    for _ in range(steps):
        _, _, term, trunc, _ = env.step(int(rng.integers(3)))
        length += 1
        if term or trunc:
            lengths.append(length)
            length = 0
            env.reset()
    env.close()
    return lengths


@pytest.mark.slow
def test_ray_workers_share_one_curriculum(monkeypatch: pytest.MonkeyPatch) -> None:
    ray = pytest.importorskip("ray")
    import shutil
    import sys
    import tempfile

    for key, value in RAY_ENV.items():
        monkeypatch.setenv(key, value)
    temp = tempfile.mkdtemp(prefix="ray-")  # short: Ray's socket paths must fit
    ray.init(
        num_cpus=2,
        include_dashboard=False,
        _node_ip_address="127.0.0.1",
        _temp_dir=temp,
        log_to_driver=False,
    )
    try:
        ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])
        shared = SharedCurriculum("mountain-car", "alp-gmm", seed=6, backend="ray")
        play = ray.remote(num_cpus=1)(ray_worker)
        lengths = ray.get([play.remote(shared.env_fn(i), 600, i) for i in range(2)])
        check_one_curriculum(shared, dict(enumerate(lengths)))
        assert shared.workers == []  # both closed their envs
        state = shared.state_dict()
        shared.close()
        with pytest.raises(RuntimeError, match="closed"):
            _ = shared.curriculum
        again = SharedCurriculum("mountain-car", "alp-gmm", seed=6, backend="ray")
        again.load_state_dict(state)
        assert again.state_dict() == state
        again.close()
    finally:
        ray.shutdown()
        shutil.rmtree(temp, ignore_errors=True)
