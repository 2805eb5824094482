"""`SharedCurriculum`: one teacher for the envs of many worker processes, with real
processes (gymnasium's AsyncVectorEnv, SB3's SubprocVecEnv, forked workers, Ray)."""

from __future__ import annotations

import json
import multiprocessing as mp
import os
import signal
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
import pytest

from acl_llm.envs import EnvParams, get_family
from acl_llm.teachers import (
    CurriculumEnv,
    Feedback,
    SharedCurriculum,
    Teacher,
    TeacherError,
)

FORK = mp.get_context("fork")


def children() -> set[int]:
    """Pids of this process's living children (zombies are not alive)."""
    me, found = str(os.getpid()), set()
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
        except OSError:
            continue
        fields = stat.rsplit(")", 1)[1].split()
        if fields[1] == me and fields[0] != "Z":
            found.add(int(entry.name))
    return found


def shared_threads() -> list[threading.Thread]:
    return [t for t in threading.enumerate() if t.name.startswith("acl-llm-shared")]


def step_async(envs: gym.vector.VectorEnv, steps: int, seed: int = 0) -> dict[int, list[int]]:
    """Random actions through a vector env (NEXT_STEP autoreset): each worker's ended
    episode lengths."""
    rng = np.random.default_rng(seed)
    n = envs.num_envs
    envs.reset(seed=seed)
    lengths: dict[int, list[int]] = {i: [] for i in range(n)}
    running = np.zeros(n, dtype=int)
    resetting = np.zeros(n, dtype=bool)
    for _ in range(steps):
        _, _, term, trunc, _ = envs.step(rng.integers(3, size=n))
        running[~resetting] += 1
        ended = (term | trunc) & ~resetting
        for i in np.flatnonzero(ended):
            lengths[int(i)].append(int(running[i]))
            running[i] = 0
        resetting = ended
    return lengths


def check_one_curriculum(shared: SharedCurriculum, lengths: dict[int, list[int]]) -> None:
    """Every worker's ended episodes in the one curriculum: each gave its worker one
    proposal, and the steps played are those of the ended episodes."""
    curriculum = shared.curriculum
    assert shared.episodes == {w: len(ls) for w, ls in lengths.items()}
    for w, ls in lengths.items():
        assert len(ls) >= 2
        assert sum(1 for e in curriculum if e["worker"] == w) == len(ls)
    assert curriculum[0]["worker"] is None  # the first environment: every worker's
    assert sum(int(e["steps"]) for e in curriculum) == sum(map(sum, lengths.values()))
    assert shared.decisions == sum(map(len, lengths.values()))


def test_async_vector_env_workers_share_one_curriculum() -> None:
    before = children()
    shared = SharedCurriculum("mountain-car", "alp-gmm", seed=1)
    envs = gym.vector.AsyncVectorEnv([shared.env_fn(i) for i in range(4)])
    workers = [p.pid for p in envs.processes]
    assert set(workers) <= children()
    lengths = step_async(envs, 700)
    check_one_curriculum(shared, lengths)
    envs.close()
    shared.close()
    assert children() == before and not set(workers) & children()
    assert not shared_threads()


def test_subproc_vec_env_and_ppo_learn_from_one_curriculum() -> None:
    sb3 = pytest.importorskip("stable_baselines3")
    from stable_baselines3.common.vec_env import SubprocVecEnv

    before = children()
    shared = SharedCurriculum("mountain-car", "alp-gmm", seed=2)
    venv = SubprocVecEnv([shared.env_fn(i) for i in range(4)], start_method="fork")
    workers = [p.pid for p in venv.processes]
    model = sb3.PPO("MlpPolicy", venv, n_steps=256, batch_size=256, n_epochs=1, seed=0)
    model.learn(total_timesteps=2048)
    assert model.num_timesteps == 2048
    curriculum, episodes = shared.curriculum, shared.episodes
    assert sorted(episodes) == [0, 1, 2, 3] and all(n >= 2 for n in episodes.values())
    for w, n in episodes.items():
        assert sum(1 for e in curriculum if e["worker"] == w) == n
    played = sum(int(e["steps"]) for e in curriculum)  # ended episodes only
    assert 2048 - 4 * 200 < played <= 2048
    venv.close()
    shared.close()
    assert children() == before and not any(pid in children() for pid in workers)
    assert not shared_threads()


def lone_play(env: CurriculumEnv, steps: int, seed: int) -> None:
    """What AsyncVectorEnv(..., NEXT_STEP autoreset) does to its one env, on a lone env."""
    rng = np.random.default_rng(seed)
    env.reset(seed=seed)
    resetting = False
    for _ in range(steps):
        action = rng.integers(3, size=1)
        if resetting:
            env.reset()
            resetting = False
            continue
        _, _, term, trunc, _ = env.step(int(action[0]))
        resetting = term or trunc


@pytest.mark.parametrize(
    ("teacher", "options", "switch"),
    [("alp-gmm", {}, "episode_end"), ("rules", {"high_return": -1000.0}, "now")],
)
def test_one_worker_plays_the_lone_envs_curriculum(
    teacher: str, options: dict[str, Any], switch: Any
) -> None:
    kwargs: dict[str, Any] = {"horizon": 150, "seed": 7, "switch": switch}
    lone = CurriculumEnv("mountain-car", teacher, options, **kwargs)
    lone_play(lone, 1_300, seed=3)
    with SharedCurriculum("mountain-car", teacher, options, **kwargs) as shared:
        envs = gym.vector.AsyncVectorEnv([shared.env_fn(0)])
        step_async(envs, 1_300, seed=3)
        envs.close()
        curriculum = shared.curriculum
        assert [{k: e[k] for k in ("params", "steps")} for e in curriculum] == lone.curriculum
        assert len(curriculum) > 1
        assert shared.state_dict()["core"] == lone.state_dict()["core"]  # teacher included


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


def score_loop(env: Any, steps: int, seed: int) -> None:
    """Random actions; after each ended episode, a learner's score of it."""
    rng = np.random.default_rng(seed)
    env.reset(seed=seed)
    for _ in range(steps):
        _, _, term, trunc, info = env.step(int(rng.integers(3)))
        if term or trunc:
            assert info["decision"] == "pending"
            env.report_score(float(rng.random()))
            env.reset()
    env.close()


def test_a_teacher_waiting_for_the_score_gets_it_from_the_worker() -> None:
    """PLR: the worker's ``report_score`` reaches the teacher, as in a lone env."""
    lone = CurriculumEnv("mountain-car", "plr", {"buffer_size": 4}, seed=8)
    score_loop(lone, 2_000, seed=1)
    with SharedCurriculum("mountain-car", "plr", {"buffer_size": 4}, seed=8) as shared:
        proc = FORK.Process(target=lambda: score_loop(shared.env_fn(0)(), 2_000, seed=1))
        proc.start()
        proc.join(timeout=60)
        assert proc.exitcode == 0
        assert shared.state_dict()["core"] == lone.state_dict()["core"]
        assert shared.decisions == 10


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


def test_state_round_trips_across_processes() -> None:
    def fresh() -> SharedCurriculum:
        return SharedCurriculum("mountain-car", "alp-gmm", seed=5)

    a = fresh()
    envs = gym.vector.AsyncVectorEnv([a.env_fn(i) for i in range(2)])
    step_async(envs, 650)
    envs.close()
    state = json.loads(json.dumps(a.state_dict()))
    b = fresh()
    b.load_state_dict(state)
    assert b.state_dict() == state and b.curriculum == a.curriculum
    env = b.env_fn(0)()  # a worker connected: loading now is refused, the hub goes on
    with pytest.raises(ValueError, match="before any worker connects"):
        b.load_state_dict(state)
    env.close()
    assert b.state_dict() == state
    for shared in (a, b):  # both go on the same way, in a new worker process
        envs = gym.vector.AsyncVectorEnv([shared.env_fn(0)])
        step_async(envs, 450, seed=11)
        envs.close()
    assert b.state_dict() == a.state_dict()
    a.close()
    b.close()


def error_in_fork(fn: Any) -> str:
    """Call ``fn`` in a forked process; the message of what it raised ('' if nothing)."""
    recv, send = FORK.Pipe(duplex=False)

    def target() -> None:
        try:
            fn()
            send.send("")
        except Exception as exc:
            send.send(f"{type(exc).__name__}: {exc}")

    proc = FORK.Process(target=target)
    proc.start()
    proc.join(timeout=30)
    return str(recv.recv())


def test_curriculum_env_shared_refuses_worker_processes() -> None:
    fns = CurriculumEnv.shared(2, "mountain-car", "dr", horizon=100)
    assert "use acl_llm.teachers.SharedCurriculum" in error_in_fork(fns[1])
    assert error_in_fork(SharedCurriculum("mountain-car", "dr").env_fn(1)) == ""
    with pytest.raises(Exception):  # noqa: B017 - the worker's error, relayed by gymnasium
        gym.vector.AsyncVectorEnv(fns).close()


@pytest.mark.parametrize(
    ("kwargs", "error"),
    [
        ({"horizon": float("nan")}, "horizon must be a whole number"),
        ({"horizon": float("inf")}, "horizon must be a whole number"),
        ({"horizon": 2.5}, "horizon must be a whole number"),
        ({"total_steps": float("nan")}, "total_steps must be a whole number"),
        ({"n_envs": 0}, "n_envs must be a whole number, at least 1"),
        ({"backend": "carrier-pigeon"}, "backend must be"),
    ],
)
def test_bad_arguments_are_refused(kwargs: dict[str, Any], error: str) -> None:
    with pytest.raises(ValueError, match=error):
        SharedCurriculum("mountain-car", "dr", **kwargs)
    if "backend" not in kwargs:
        with pytest.raises(ValueError, match=error):
            CurriculumEnv("mountain-car", "dr", **kwargs)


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
