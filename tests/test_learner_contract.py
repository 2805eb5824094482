"""The shared parts of the `Learner` contract: each learner's own config class, save and
load in the base on `state_dict`, the space check and the metrics row."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
from pydantic import BaseModel, ConfigDict

from acl_llm.learners import METRIC_KEYS, DoubleDQN, DQNConfig, FastDQN
from acl_llm.learners.base import metrics_row
from acl_llm.runner.experiment.registry import LEARNERS


@pytest.mark.parametrize("name", LEARNERS.names())
def test_each_learner_builds_its_own_config_class(name):
    if name.startswith("sb3-"):
        pytest.importorskip("stable_baselines3")
    cls = LEARNERS.get(name)
    config = cls.make_config(DQNConfig(eval_every=700), {}, 11)
    assert type(config) is cls.Config
    assert config.seed == 11 and config.eval_every == 700


class WideConfig(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)

    width: int = 8
    seed: int = 0


class Wide(DoubleDQN):
    """A learner configured by another class than the run's `DQNConfig`."""

    Config = WideConfig


def test_a_learner_configured_otherwise_maps_the_run_settings_or_is_refused():
    with pytest.raises(TypeError, match="Wide is configured by WideConfig, not by DQNConfig"):
        Wide.make_config(DQNConfig(), {}, 0)

    class Mapped(Wide):
        @classmethod
        def config_values(cls, defaults: BaseModel) -> dict[str, int]:
            return {"width": max(defaults.hidden)}  # type: ignore[attr-defined]

    config = Mapped.make_config(DQNConfig(hidden=(32, 4)), {}, 5)
    assert config == WideConfig(width=32, seed=5)
    assert Mapped.make_config(DQNConfig(), {"width": 3}, 1) == WideConfig(width=3, seed=1)


@pytest.mark.parametrize("cls", [DoubleDQN, FastDQN], ids=["double-dqn", "fast-dqn"])
def test_a_state_dict_restores_in_memory_as_its_file_does(cls, family, tmp_path):
    params = family.params(family.default_params)
    config = DQNConfig(learning_starts=50, seed=4, eval_every=10**9)
    a = cls.for_env(family.make(params, 0), config)
    a.train(family.make(params, 1), 120)
    a.save(tmp_path / "a.pt", include_memory=True)
    from_file, in_memory = (cls.for_env(family.make(params, 0), config) for _ in range(2))
    from_file.load(tmp_path / "a.pt")
    in_memory.load_state_dict(a.state_dict(include_memory=True))
    logs = [b.train(family.make(params, 1), 60).episodes for b in (from_file, in_memory)]
    obs = np.random.default_rng(0).normal(size=(7, 8)).astype(np.float32)
    assert np.array_equal(from_file.act(obs), in_memory.act(obs))
    assert logs[0] == logs[1] and from_file.step == in_memory.step == 180


def test_a_learner_refuses_other_spaces():
    env = gym.make("MountainCarContinuous-v0")
    for cls in (DoubleDQN, FastDQN):
        with pytest.raises(TypeError, match=f"{cls.__name__} needs a Box observation"):
            cls.for_env(env)


def test_a_metrics_row_has_every_key_and_nan_without_episodes():
    row = metrics_row(7, np.array([[1.0], [3.0]]), np.array([[10], [20]]), (0.5, 1, 2, 0), 0.25)
    assert tuple(row) == METRIC_KEYS
    assert row["eval_return_mean"] == 2.0 and row["eval_length_mean"] == 15.0
    assert row["q_max"] == 2.0 and row["epsilon"] == 0.25 and row["step"] == 7.0
    empty = metrics_row(0, [], [], (math.nan,) * 4, 1.0)
    assert math.isnan(empty["eval_return_mean"]) and math.isnan(empty["loss"])
