"""`SharedCurriculum`: one teacher for the envs of many worker processes, with real
processes (gymnasium's AsyncVectorEnv, SB3's SubprocVecEnv, forked workers); faults and Ray:
tests/test_shared_faults.py."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from shared_checks import FORK, check_one_curriculum, children, shared_threads, step_async

from acl_llm.envs import EnvParams, get_family
from acl_llm.teachers import CurriculumEnv, Feedback, SharedCurriculum, Teacher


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


@dataclass
class Stepper(Teacher):
    """A chunk teacher: one step harder at every decision; records the feedback."""

    seen: list[Feedback] = field(default_factory=list)

    def initial(self) -> EnvParams:
        return self.family.space.from_difficulty(np.zeros(2))  # type: ignore[return-value]

    def next(self, feedback: Feedback) -> EnvParams:
        self.seen.append(feedback)
        level = min(0.1 * len(self.seen), 1.0)
        return self.family.space.from_difficulty(np.full(2, level))  # type: ignore[return-value]


def test_the_steps_of_every_worker_count_towards_the_horizon() -> None:
    family = get_family("mountain-car")
    teacher = Stepper(family)
    with SharedCurriculum(family, teacher, horizon=300, seed=0) as shared:
        envs = gym.vector.AsyncVectorEnv([shared.env_fn(i) for i in range(4)])
        step_async(envs, 500)
        envs.close()
        steps = [fb.step for fb in teacher.seen]
        # 4 x 500 vector steps, less the resets: a decision every 300 steps of all four
        assert len(steps) == shared.state_dict()["steps"] // 300 >= 5
        assert all(0 <= s - 300 * (k + 1) < 4 for k, s in enumerate(steps)), steps
        curriculum = shared.curriculum
        assert len(curriculum) == len(steps) + 1 and {e["worker"] for e in curriculum} == {None}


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
    with SharedCurriculum("mountain-car", "dr") as shared:
        assert error_in_fork(shared.env_fn(1)) == ""  # a worker of a shared curriculum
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
