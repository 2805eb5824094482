"""The runner's per-episode decision points, with a real Double DQN on a tiny fake env."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
import pytest
from cliargs import split_argv
from pydantic import Field

from acl_llm.envs import EnvFamily, EnvParams, get_family
from acl_llm.learners import DoubleDQN, DQNConfig
from acl_llm.runner import cli
from acl_llm.runner.experiment.loop import CurriculumRun
from acl_llm.teachers import Feedback, Teacher


class CorridorParams(EnvParams):
    length: float = Field(ge=3.0, le=12.0, json_schema_extra={"harder": "up"})


class Corridor(gym.Env):
    """Episodes last about ``length`` steps; counts every episode that ends."""

    ended: ClassVar[list[int]] = []

    def __init__(self, length: float) -> None:
        self.length = length
        self.observation_space = gym.spaces.Box(-1.0, 1.0, (2,), dtype=np.float32)
        self.action_space = gym.spaces.Discrete(2)
        self._t = 0
        self._horizon = 0

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple:
        super().reset(seed=seed)
        self._t = 0
        self._horizon = int(self.length) + int(self.np_random.integers(0, 3))
        return np.zeros(2, dtype=np.float32), {}

    def step(self, action: int) -> tuple:
        self._t += 1
        done = self._t >= self._horizon
        if done:
            Corridor.ended.append(self._t)
        obs = np.array([self._t / 15.0, action], dtype=np.float32)
        return obs, float(action), done, False, {}


def set_length(env: gym.Env, params: EnvParams) -> None:
    env.unwrapped.length = params.length  # type: ignore[attr-defined]


def corridor_family(fast: bool) -> EnvFamily:
    return EnvFamily(
        "corridor",
        CorridorParams,
        build=lambda p: Corridor(p.length),
        description="",
        solved_return=10.0,
        default_params={"length": 5.0},
        reparametrize=set_length if fast else None,
    )


@dataclass
class CountingTeacher(Teacher):
    """Records every decision; proposes a new length each time unless ``keep``."""

    decides: ClassVar = "episode"
    keep: bool = False
    seen: list[Feedback] = field(default_factory=list)

    def initial(self) -> EnvParams:
        return self.family.params({"length": 3.0})

    def next(self, feedback: Feedback) -> EnvParams:
        self.seen.append(feedback)
        if self.keep:
            return feedback.params
        return self.family.params({"length": 3.0 + (len(self.seen) % 9)})


def tiny_run(
    family: EnvFamily, teacher: Teacher, total: int = 300, validation: bool = True
) -> CurriculumRun:
    Corridor.ended.clear()
    learner = DoubleDQN.for_env(
        Corridor(3.0),
        DQNConfig(hidden=(8,), batch_size=8, learning_starts=50, eval_every=100, buffer_size=500),
    )
    run = CurriculumRun(
        family=family,
        learner=learner,
        teacher=teacher,
        env_rng=np.random.default_rng(0),
        steps_per_env=120,
        n_envs=2,
        total_steps=total,
        eval_episodes=2,
        eval_every=100,
        validation_set=family.test_set(2, seed=5) if validation else (),
        validation_seed=1,
    )
    run.run()
    return run


@pytest.mark.parametrize("fast", [False, True], ids=["new-env", "reparametrize"])
def test_one_decision_and_one_curriculum_entry_per_training_episode(fast: bool) -> None:
    family = corridor_family(fast)
    teacher = CountingTeacher(family)
    run = tiny_run(family, teacher)
    validation_episodes = 3 * 2  # 3 eval points x 2 validation envs, counted by Corridor too
    training_episodes = len(Corridor.ended) - validation_episodes
    assert run.decisions == len(teacher.seen) == training_episodes
    lengths = [fb.episode_length for fb in teacher.seen]
    assert [fb.steps_in_env for fb in teacher.seen] == lengths  # one episode per env
    steps = [c.steps for c in run.curriculum]
    assert sum(steps) == 300
    assert steps[: len(lengths)] == lengths  # each entry holds exactly its episode
    assert len(run.curriculum) in (len(lengths), len(lengths) + 1)  # + a cut-off last one
    assert all(s > 0 for s in steps)
    # every played env has the proposed parameters, in order
    expected = [3.0] + [3.0 + (k % 9) for k in range(1, len(lengths) + 1)]
    assert [c.params.length for c in run.curriculum] == expected[: len(run.curriculum)]
    assert [fb.params.length for fb in teacher.seen] == expected[: len(lengths)]
    assert len(run.rows) == 3


def test_a_teacher_that_keeps_its_env_leaves_one_entry() -> None:
    family = corridor_family(fast=False)
    teacher = CountingTeacher(family, keep=True)
    run = tiny_run(family, teacher, validation=False)
    assert run.decisions == len(teacher.seen) > 10
    assert [c.steps for c in run.curriculum] == [300]
    steps_in_env = [fb.steps_in_env for fb in teacher.seen]
    assert steps_in_env == list(np.cumsum([fb.episode_length for fb in teacher.seen]))


def test_lunar_lander_reparametrize_takes_effect_at_reset() -> None:
    family = get_family("lunar-lander")
    env = family.make(family.params(family.default_params), seed=0)
    new = family.params({"gravity": -3.5, "wind_power": 12.0, "turbulence_power": 1.5})
    assert family.switch(env, new, seed=1) is env
    env.reset()
    inner: Any = env.unwrapped
    assert tuple(inner.world.gravity) == pytest.approx((0.0, -3.5))
    assert (inner.wind_power, inner.turbulence_power) == (12.0, 1.5)
    env.close()


def test_compare_episode_teacher_against_episode_baseline(tmp_path: Path) -> None:
    out = tmp_path / "run"
    code = cli.main(
        [
            *split_argv(
                "compare --preset smoke --teacher alp-gmm --baseline dr --total-steps 600 "
                "--steps-per-env 300 --eval-every 300 --eval-episodes 2 --test-envs 1 "
                "--test-episodes 1 --teacher-option bootstrap=2 --teacher-option fit_every=2 "
                "--teacher-option k_min=1 --teacher-option k_max=2 --baseline-option"
            ),
            'box={"wind_power": [0, 5]}',
            "--out",
            str(out),
            "--quiet",
        ]
    )
    assert code == 0
    summary = json.loads((out / "summary.json").read_text())
    for model in ("model1", "model2"):
        curriculum = json.loads((out / model / "curriculum.json").read_text())
        assert sum(c["steps"] for c in curriculum) == 600
        assert summary[model]["decisions"] in (len(curriculum), len(curriculum) - 1)
        assert len(curriculum) > 2  # several episodes, each its own environment
        assert (out / model / "teacher_state.json").exists()
        rows = [
            json.loads(line) for line in (out / model / "metrics.jsonl").read_text().splitlines()
        ]
        assert len(rows) == 2
    winds = [
        c["params"]["wind_power"]
        for c in json.loads((out / "model2" / "curriculum.json").read_text())
    ]
    assert max(winds) <= 5.0
    state = json.loads((out / "model1" / "teacher_state.json").read_text())
    assert len(state["returns"]) == summary["model1"]["decisions"]
