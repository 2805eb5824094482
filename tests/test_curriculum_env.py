"""`CurriculumEnv`: a teacher's curriculum as a gymnasium env stepped by any loop."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from acl_llm.envs import EnvParams, get_family
from acl_llm.teachers import CurriculumEnv, Feedback, Teacher, TeacherError, build_teacher
from acl_llm.teachers.llm.teacher import make_builder


@dataclass
class Recorder(Teacher):
    """Proposes the easiest env, then one step harder at every decision; records feedback."""

    decides: ClassVar = "chunk"
    seen: list[Feedback] = field(default_factory=list)

    def initial(self) -> EnvParams:
        return self.family.space.from_difficulty(np.zeros(2))  # type: ignore[return-value]

    def next(self, feedback: Feedback) -> EnvParams:
        self.seen.append(feedback)
        level = min(0.1 * len(self.seen), 1.0)
        return self.family.space.from_difficulty(np.full(2, level))  # type: ignore[return-value]


@dataclass
class EpisodeRecorder(Recorder):
    decides: ClassVar = "episode"


def play(
    env: CurriculumEnv, steps: int, seed: int = 0, report: Any = None
) -> list[tuple[str, dict[str, Any]]]:
    """Random actions for ``steps`` steps; (event, info) of every reset and episode end."""
    rng = np.random.default_rng(seed)
    _, info = env.reset(seed=seed)
    events = [("reset", info)]
    for t in range(1, steps + 1):
        _, _, term, trunc, info = env.step(int(rng.integers(env.action_space.n)))
        if report is not None:
            row = report(t)
            if row is not None:
                env.report(row)
        if term or trunc:
            events.append(("end", info))
            _, info = env.reset()
            events.append(("reset", info))
    return events


@pytest.mark.parametrize("family", ["lunar-lander", "mountain-car"])
def test_check_env_passes(family: str) -> None:
    env = CurriculumEnv(family, "rules", horizon=30)
    check_env(env, skip_render_check=True)
    env.close()


@pytest.mark.parametrize("switch", ["episode_end", "now"])
def test_chunk_teacher_asked_every_horizon(switch: str) -> None:
    family = get_family("mountain-car")
    teacher = Recorder(family)
    env = CurriculumEnv(family, teacher, horizon=150, switch=switch)  # type: ignore[arg-type]
    events = play(env, 1_000)
    assert [fb.step for fb in teacher.seen] == [150, 300, 450, 600, 750, 900]
    assert [fb.steps_in_env for fb in teacher.seen] == [150] * 6 or switch == "episode_end"
    resets = [info for kind, info in events if kind == "reset"]
    ends = [info for kind, info in events if kind == "end"]
    assert resets[0]["decision"] == "switch" and resets[0]["env_index"] == 0
    assert all(set(i) >= {"params", "env_index", "decision"} for i in resets + ends)
    # each reset plays the environment the curriculum holds at that index
    for info in resets:
        assert info["params"] == env.curriculum[info["env_index"]]["params"]
    played = [i["env_index"] for i in resets if i["decision"] == "switch"]
    assert played == sorted(set(played)) and played[0] == 0
    # an environment replaced before any episode reached it was never played
    assert all(c["steps"] == 0 for k, c in enumerate(env.curriculum) if k not in played)
    assert len(played) < len(env.curriculum) or switch == "now"
    assert sum(c["steps"] for c in env.curriculum) == 1_000
    if switch == "now":  # every decision cut its episode: 200-step episodes are cut at 150
        assert len(env.curriculum) == 7
        assert [c["steps"] for c in env.curriculum[:-1]] == [150] * 6
        assert sum(1 for i in ends if i["decision"] == "switch") == 6


def test_episode_teacher_asked_at_every_episode_end() -> None:
    family = get_family("mountain-car")
    teacher = EpisodeRecorder(family)
    env = CurriculumEnv(family, teacher, horizon=10**6)
    events = play(env, 1_000)
    ends = [info for kind, info in events if kind == "end"]
    assert len(teacher.seen) == len(ends) == 5  # 200-step episodes of random actions
    assert all(fb.episode_return == -200.0 and fb.episode_length == 200 for fb in teacher.seen)
    assert all(info["decision"] == "switch" for info in ends[:4])
    assert [c["steps"] for c in env.curriculum] == [200] * 5 + [0]  # the next one: unplayed
    # the env played from each reset is the one the teacher proposed
    inner: Any = env._env.unwrapped
    assert (inner.force, inner.gravity) == tuple(env.params.as_dict().values())


def test_reported_rows_reach_the_teacher_and_replace_training_rows() -> None:
    family = get_family("mountain-car")
    teacher = Recorder(family)
    env = CurriculumEnv(family, teacher, horizon=500)
    play(env, 500)  # no report: rows of the two training episodes
    first = teacher.seen[0]
    assert first.rows_source == "training episodes"
    assert [r["eval_return_mean"] for r in first.rows] == [-200.0, -200.0]
    assert [r["step"] for r in first.rows] == [200.0, 400.0]

    def report(t: int) -> dict[str, float] | None:
        return {"step": t, "eval_return_mean": -float(t), "loss": 0.5} if t % 100 == 0 else None

    play(env, 500, report=report)
    second = teacher.seen[1]
    assert second.rows_source == "evaluation"
    # the decision is taken in the step that completes the horizon: a row the loop
    # reports after that step reaches the next decision
    assert [r["eval_return_mean"] for r in second.rows] == [-100.0, -200.0, -300.0, -400.0]
    assert all(r["env_index"] == 1 and r["loss"] == 0.5 for r in second.rows)
    assert env.rows[:-1] == list(second.rows) and env.rows[-1]["eval_return_mean"] == -500.0


def test_llm_prompt_says_when_rows_are_training_episodes() -> None:
    family = get_family("lunar-lander")
    teacher = build_teacher(family, "llm", {"model": "mock/rules"}, 0)
    builder = make_builder(family, teacher.prompts, 0.1, 5, 10**6, lambda messages: 0)
    rows = ({"step": 100.0, "env_index": 0, "eval_return_mean": -50.0},)
    params = family.params(family.default_params)
    texts = {}
    for source in ("evaluation", "training episodes"):
        fb = Feedback(
            step=100, env_index=0, params=params, steps_in_env=100, rows=rows, rows_source=source
        )
        texts[source] = builder.next_messages(fb)[-1]["content"]
    assert "training episodes" in texts["training episodes"]
    assert "reported no evaluation" not in texts["evaluation"]


def test_vector_env_one_teacher_per_copy() -> None:
    envs = gym.vector.SyncVectorEnv(
        [lambda i=i: CurriculumEnv("mountain-car", "dr", horizon=100, seed=i) for i in range(3)]
    )
    envs.reset(seed=0)
    for _ in range(450):
        envs.step(envs.action_space.sample())
    reports = envs.get_attr("curriculum")
    assert [len(c) for c in reports] == [3, 3, 3]  # 2 ended episodes each, + the next env
    assert reports[0][0]["params"] != reports[1][0]["params"]  # own seeds, own teachers
    envs.call("report", {"eval_return_mean": 1.0})
    assert [rows[-1]["eval_return_mean"] for rows in envs.get_attr("rows")] == [1.0] * 3
    envs.close()


def test_vector_env_shared_teacher() -> None:
    family = get_family("mountain-car")
    teacher = Recorder(family)
    fns = CurriculumEnv.shared(3, family, teacher, horizon=90, seed=5, switch="now")
    envs = gym.vector.SyncVectorEnv(fns, autoreset_mode=gym.vector.AutoresetMode.SAME_STEP)
    envs.reset(seed=0)
    for _ in range(100):
        envs.step(envs.action_space.sample())
    # 300 steps over 3 copies: decisions at 90, 180, 270 steps of all copies together
    assert [fb.step for fb in teacher.seen] == [90, 180, 270]
    curricula = envs.get_attr("curriculum")
    assert curricula[0] == curricula[1] == curricula[2]
    assert len(curricula[0]) == 4 and sum(c["steps"] for c in curricula[0]) == 300
    # with switch="now" every copy plays the current environment within a step
    assert envs.get_attr("env_index") == (3, 3, 3)
    envs.call("report", {"eval_return_mean": 7.0})
    assert teacher.seen[-1].rows_source == "training episodes"
    assert envs.get_attr("rows")[0] == [{"eval_return_mean": 7.0, "step": 300.0, "env_index": 3}]
    envs.close()


def test_shared_copy_zero_plays_what_a_lone_env_plays() -> None:
    family = get_family("mountain-car")
    lone = CurriculumEnv(family, build_teacher(family, "dr", {}, 1), horizon=50, seed=2)
    shared = CurriculumEnv.shared(
        1, family, build_teacher(family, "dr", {}, 1), horizon=50, seed=2
    )[0]()
    assert play(lone, 700) == play(shared, 700)
    assert lone.curriculum == shared.curriculum


def test_state_dict_continues_the_curriculum() -> None:
    family = get_family("mountain-car")

    def make() -> CurriculumEnv:
        return CurriculumEnv(family, "rules", {"high_return": -1000.0}, horizon=300, seed=4)

    a = make()
    play(a, 400, seed=1)
    a.reset()  # at an episode boundary
    state = a.state_dict()
    b = make()
    b.load_state_dict(state)
    with pytest.raises(gym.error.ResetNeeded):
        b.step(0)
    rng = np.random.default_rng(9)
    for env in (a, b):
        env.reset()
    outcomes = {id(a): [], id(b): []}
    for _ in range(700):
        action = int(rng.integers(3))
        for env in (a, b):
            obs, reward, term, trunc, info = env.step(action)
            outcomes[id(env)].append((obs.tolist(), reward, term, trunc, info))
            if term or trunc:
                env.reset()
    assert outcomes[id(a)] == outcomes[id(b)]
    assert a.curriculum == b.curriculum and len(a.curriculum) == 2
    assert a.teacher.state_dict() == b.teacher.state_dict()


def test_total_steps_and_n_envs_end_the_curriculum() -> None:
    family = get_family("mountain-car")
    env = CurriculumEnv(family, Recorder(family), horizon=100, n_envs=3)
    play(env, 450)
    assert env.done and len(env.curriculum) == 3  # the third decision asked for a 4th
    assert env.decisions == 3
    env = CurriculumEnv(family, Recorder(family), horizon=100, total_steps=250, switch="now")
    play(env, 400)
    assert env.done and env.decisions == 2
    assert [c["steps"] for c in env.curriculum] == [100, 100, 200]


@pytest.mark.parametrize(
    ("kwargs", "error"),
    [
        ({"teacher": "nope"}, "unknown teacher 'nope'"),
        ({"family": "nope"}, "unknown env family 'nope' (known: cart-pole, cart-pole-infeasible"),
        ({"teacher_options": {"nope": 1}}, "nope"),
        ({"horizon": 0}, "horizon must be a whole number, at least 1"),
        ({"horizon": float("nan")}, "horizon must be a whole number"),
        ({"horizon": 2.5}, "horizon must be a whole number"),
        ({"total_steps": float("inf")}, "total_steps must be a whole number"),
        ({"switch": "later"}, "switch must be"),
    ],
)
def test_bad_arguments_raise(kwargs: dict[str, Any], error: str) -> None:
    with pytest.raises((ValueError, KeyError, TeacherError)) as info:
        CurriculumEnv(**kwargs)
    assert error in str(info.value)


def test_rows_without_report_are_finite_training_returns() -> None:
    env = CurriculumEnv("mountain-car", "rules", horizon=10**6)
    play(env, 600)
    assert [r["eval_return_mean"] for r in env.rows] == [-200.0] * 3
    assert all(math.isfinite(r["eval_length_mean"]) for r in env.rows)
