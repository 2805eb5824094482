"""`CurriculumCallback`: SB3's evaluation and losses reach ``report`` of the training env
(here a tiny wrapper; the real receiver is a ``CurriculumEnv``)."""

from __future__ import annotations

import math

import gymnasium as gym
import pytest

pytest.importorskip("stable_baselines3")

from stable_baselines3 import DQN, PPO
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv

from acl_llm.learners import METRIC_KEYS
from acl_llm.learners.sb3_callback import CurriculumCallback


class Reporting(gym.Wrapper):
    """Keeps the rows handed to ``report``, as a curriculum env would read them."""

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        self.rows: list[dict[str, float]] = []

    def report(self, row: dict[str, float]) -> None:
        self.rows.append(row)


def test_ppo_evaluation_and_loss_reach_report():
    env = Reporting(gym.make("CartPole-v1"))
    model = PPO(
        "MlpPolicy",
        env,
        n_steps=64,
        batch_size=32,
        n_epochs=1,
        seed=0,
        device="cpu",
        policy_kwargs={"net_arch": [8]},
    )
    callback = CurriculumCallback(
        eval_every=64, eval_env=Monitor(gym.make("CartPole-v1")), eval_episodes=2
    )
    model.learn(256, callback=callback)
    rows = env.rows  # found under SB3's Monitor and DummyVecEnv through get_wrapper_attr
    assert rows == callback.rows and [r["step"] for r in rows] == [64, 128, 192, 256]
    assert all(tuple(r) == METRIC_KEYS for r in rows)
    assert all(r["eval_return_min"] <= r["eval_return_mean"] <= r["eval_return_max"] for r in rows)
    assert math.isnan(rows[0]["loss"])  # no update before the first rollout is full
    assert all(math.isfinite(r["loss"]) for r in rows[1:])
    assert all(math.isnan(r["epsilon"]) and math.isnan(r["q_mean"]) for r in rows)


def test_dqn_without_eval_env_reports_training_episodes_to_every_copy():
    envs = DummyVecEnv([lambda: Reporting(gym.make("CartPole-v1")) for _ in range(2)])
    model = DQN(
        "MlpPolicy",
        envs,
        learning_starts=50,
        train_freq=1,
        seed=0,
        device="cpu",
        policy_kwargs={"net_arch": [8]},
    )
    callback = CurriculumCallback(eval_every=100)
    model.learn(300, callback=callback)
    per_copy = envs.get_attr("rows")
    assert per_copy[0] == per_copy[1] == callback.rows and len(callback.rows) >= 2
    last = callback.rows[-1]
    assert math.isfinite(last["loss"]) and 0 <= last["epsilon"] <= 1
    assert last["eval_return_mean"] == last["eval_length_mean"]  # CartPole: reward 1 a step
    assert last["eval_return_mean"] >= 8


def test_reporting_to_an_env_without_report_fails_loudly():
    model = PPO("MlpPolicy", gym.make("CartPole-v1"), n_steps=32, batch_size=16, device="cpu")
    with pytest.raises(AttributeError, match="report"):
        model.learn(32, callback=CurriculumCallback(eval_every=32))
