"""The Stable-Baselines3 learners (sb3-dqn, sb3-ppo) behind the `Learner` contract."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
import torch

pytest.importorskip("stable_baselines3")

from acl_llm.learners import METRIC_KEYS, DQNConfig
from acl_llm.learners.sb3 import SB3DQN, SB3PPO, SB3Learner
from acl_llm.runner.experiment.checkpoint import RecordingEnv

# Small cycles, so that pieces of training cut through rollouts and train_freq cycles.
OPTIONS = {
    SB3DQN: {"learning_starts": 200, "train_freq": 4, "buffer_size": 5_000},
    SB3PPO: {"n_steps": 256, "batch_size": 64, "n_epochs": 2},
}
BOTH = pytest.mark.parametrize("cls", [SB3DQN, SB3PPO], ids=["sb3-dqn", "sb3-ppo"])


def make(cls: type[SB3Learner], family, seed: int = 3, eval_every: int = 500) -> SB3Learner:
    config = cls.make_config(DQNConfig(eval_every=eval_every), OPTIONS[cls], seed)
    return cls.for_env(family.make(family.params(family.default_params), 0), config)


def env(family, seed: int = 1, params: dict | None = None) -> RecordingEnv:
    p = family.params({**family.default_params, **(params or {})})
    return RecordingEnv(family.make(p, seed), seed)


def weights(learner: SB3Learner) -> list[torch.Tensor]:
    return [p.detach().clone() for p in learner.model.policy.parameters()]


def same(a: list[torch.Tensor], b: list[torch.Tensor]) -> bool:
    return all(torch.equal(x, y) for x, y in zip(a, b, strict=True))


@BOTH
def test_learns_a_few_thousand_steps_through_the_adapter(cls, family):
    learner = make(cls, family)
    before = weights(learner)
    e, evals = env(family), [family.make(family.params(family.default_params), 7)]
    log = learner.train(e, 2_000, eval_envs=evals)
    log2 = learner.train(e, 1_000, eval_envs=evals)
    assert learner.step == 3_000 and log.steps == 2_000 and log2.steps == 1_000
    rows = log.rows + log2.rows
    assert [r["step"] for r in rows] == [500.0 * k for k in range(1, 7)]
    assert all(tuple(r) == METRIC_KEYS for r in rows)
    assert all(math.isfinite(r["eval_return_mean"]) for r in rows)
    assert math.isfinite(rows[-1]["loss"])  # SB3's train/loss since the previous row
    assert all(math.isnan(r["q_mean"]) for r in rows)  # SB3 gives no Q values
    assert log.episodes and sum(n for _, n in log.episodes) <= 2_000
    assert not same(before, weights(learner))
    if cls is SB3DQN:  # the paper's multiplicative decay, over the whole run
        assert learner.epsilon == pytest.approx(max(0.05, 0.9999**3_000))
        assert rows[-1]["epsilon"] == pytest.approx(0.9999**3_000)


@BOTH
def test_pieces_give_what_one_call_gives_and_learners_do_not_disturb_each_other(cls, family):
    alone = make(cls, family)
    alone.train(env(family), 1_000)
    a, b = make(cls, family), make(cls, family, seed=4)  # trained interleaved
    ea, eb = env(family), env(family, seed=2)
    state = np.random.get_state()[1].copy(), torch.get_rng_state()
    for n in (137, 500, 363):  # not multiples of n_steps (256) or train_freq (4)
        a.train(ea, n)
        b.train(eb, n)
    assert np.array_equal(np.random.get_state()[1], state[0])  # the caller's generators
    assert torch.equal(torch.get_rng_state(), state[1])
    assert a.step == b.step == 1_000
    assert same(weights(alone), weights(a)) and not same(weights(a), weights(b))


@BOTH
def test_a_full_checkpoint_resumes_exactly(cls, family, tmp_path):
    learner = make(cls, family, eval_every=250)
    e = env(family)
    learner.train(e, 700)  # mid-rollout, mid-episode
    learner.save(tmp_path / "learner.pt", include_memory=True)
    other = make(cls, family, seed=99, eval_every=250)
    other.load(tmp_path / "learner.pt")
    rebuilt = RecordingEnv.rebuild(
        lambda seed: family.make(family.params(family.default_params), seed), e.snapshot()
    )
    evals = lambda: [family.make(family.params(family.default_params), 9)]  # noqa: E731
    a, b = learner.train(e, 600, eval_envs=evals()), other.train(rebuilt, 600, eval_envs=evals())
    assert a.rows == b.rows and a.episodes == b.episodes and len(a.rows) == 3
    assert same(weights(learner), weights(other)) and other.step == 1_300


def test_a_model_without_memory_loads_for_acting_and_starts_a_fresh_episode(family, tmp_path):
    learner = make(SB3PPO, family)
    learner.train(env(family), 300)
    learner.save(tmp_path / "model.pt")
    other = make(SB3PPO, family, seed=5)
    other.load(tmp_path / "model.pt")
    obs = np.random.default_rng(0).normal(size=(6, 8)).astype(np.float32)
    assert np.array_equal(learner.act(obs), other.act(obs)) and other.act(obs).shape == (6,)
    assert other.model._last_obs is None and other.step == 300
    with pytest.raises(ValueError, match="'sb3-ppo' learner cannot be loaded into 'sb3-dqn'"):
        make(SB3DQN, family).load(tmp_path / "model.pt")


class Counting(gym.Wrapper):
    """Counts the steps and resets an env gets."""

    def __init__(self, inner: gym.Env) -> None:
        super().__init__(inner)
        self.steps = self.resets = 0

    def step(self, action):
        self.steps += 1
        return self.env.step(action)

    def reset(self, **kwargs):
        self.resets += 1
        return self.env.reset(**kwargs)


def test_a_new_env_starts_a_fresh_episode_and_the_episode_hook_switches_env(family):
    learner = make(SB3DQN, family)
    first, second = Counting(env(family)), Counting(env(family, 5, {"gravity": -5.0}))
    a = learner.train(first, 30)
    b = learner.train(first, 20)  # the same env: the running episode goes on
    assert first.steps == 50 and first.resets == 1 + len(a.episodes) + len(b.episodes)
    learner.train(second, 10)  # another env: a fresh episode on it
    assert second.steps == 10 and second.resets == 1 and first.steps == 50
    third = Counting(env(family, 8, {"gravity": -3.0}))
    calls: list[tuple[float, int]] = []

    def hook(ret: float, length: int) -> gym.Env | None:
        calls.append((ret, length))
        return third if len(calls) == 1 else None

    log = learner.train(second, 600, on_episode_end=hook)
    assert calls == log.episodes and calls
    # the first episode ended on `second`; every later step was on the env the hook gave
    assert second.steps == calls[0][1] and third.steps == 600 - (calls[0][1] - 10)
    assert learner.step == 660 and second.resets == 1


def plain_attributes(obj) -> dict:
    """``obj``'s attributes that are numbers, flags, arrays or None (what a state holds)."""
    return {
        k: v
        for k, v in vars(obj).items()
        if k != "start_time" and (v is None or isinstance(v, bool | int | float | np.ndarray))
    }


@BOTH
def test_a_saved_file_restores_every_counter_and_array_sb3_holds(cls, family, tmp_path):
    learner = make(cls, family)
    learner.train(env(family), 512)  # PPO: a full rollout, trained; DQN: mid-episode
    learner.save(tmp_path / "learner.pt", include_memory=True)
    other = make(cls, family, seed=99)
    other.load(tmp_path / "learner.pt")
    assert other.config == learner.config
    for a, b in (
        (learner.model, other.model),
        (
            getattr(learner.model, "replay_buffer", None),
            getattr(other.model, "replay_buffer", None),
        ),
        (
            getattr(learner.model, "rollout_buffer", None),
            getattr(other.model, "rollout_buffer", None),
        ),
    ):
        if a is None:
            continue
        mine, theirs = plain_attributes(a), plain_attributes(b)
        assert mine.keys() == theirs.keys()
        for key, value in mine.items():
            if isinstance(value, np.ndarray):
                assert np.array_equal(value, theirs[key]) and value.dtype == theirs[key].dtype, key
            else:
                assert value == theirs[key], key
    assert same(weights(learner), weights(other))
    ours, loaded = (
        learner.model.policy.optimizer.state_dict(),
        other.model.policy.optimizer.state_dict(),
    )
    assert ours["param_groups"] == loaded["param_groups"]
    for i, s in ours["state"].items():
        assert all(torch.equal(v, loaded["state"][i][k]) for k, v in s.items())
    assert torch.load(tmp_path / "learner.pt", weights_only=True)["name"] == cls.name
