"""FastDQN computes what the autograd DoubleDQN computes, and keeps its state."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from acl_llm.learners import (
    DoubleDQN,
    DQNConfig,
    FastDQN,
    TrainJob,
    flat_mlp,
    run_episodes,
    run_episodes_parallel,
)
from acl_llm.learners.batch_replay import BatchReplay
from acl_llm.runner.experiment.checkpoint import RecordingEnv

B = 64


def _batch(rng: np.random.Generator) -> tuple[np.ndarray, ...]:
    o = rng.normal(size=(B, 8)).astype(np.float32)
    o2 = rng.normal(size=(B, 8)).astype(np.float32)
    a = rng.integers(4, size=B)
    r = (rng.normal(size=B) * 10).astype(np.float32)
    d = (rng.random(B) < 0.1).astype(np.float32)
    return o, a, r, o2, d


@pytest.mark.parametrize("loss, clip", [("mse", 10.0), ("huber", 0.5), ("mse", None)])
def test_fast_update_matches_autograd(family, loss, clip):
    """Same initial weights, same batches -> same parameters (float tolerance)."""
    cfg = DQNConfig(seed=3, loss=loss, max_grad_norm=clip, lr=1e-2)
    plain = DoubleDQN(8, 4, cfg)
    fast = FastDQN.for_env(family.make(family.params(family.default_params), 0), cfg)
    b = fast.batch
    assert np.array_equal(flat_mlp.from_module(plain.q, b.mlp), b.params[0])
    rng = np.random.default_rng(0)
    for i in range(60):
        o, a, r, o2, d = _batch(rng)
        plain.memory.sample = lambda _rng, _n, batch=(o, a, r, o2, d): batch
        plain._update()
        pair = np.concatenate([b.mlp.augment(o), b.mlp.augment(o2)])[None]
        b._learn(np.array([0]), slice(None), pair, a[None], r[None], d[None])
        if i % 20 == 19:  # a target copy, as every C steps
            plain.target.load_state_dict(plain.q.state_dict())
            b.target[:] = b.params
    np.testing.assert_allclose(b.params[0], flat_mlp.from_module(plain.q, b.mlp), atol=2e-5)
    # Adam moments too: the next steps stay in agreement.
    state = plain.optimizer.state_dict()["state"]
    assert state[0]["step"] == b.adam.t[0] == 60


def test_train_together_equals_alone(family):
    """K=3 runs stepped in lock-step give each run exactly its lone result."""
    params = family.params({"gravity": -9.0, "wind_power": 5.0, "turbulence_power": 0.5})
    cfg = DQNConfig(learning_starts=200, eval_every=400, target_update_every=300)

    def envs(s):
        return family.make(params, 100 + s), [family.make(params, 200 + s)]

    alone = []
    for s in range(3):
        env, evals = envs(s)
        learner = FastDQN.for_env(env, cfg.model_copy(update={"seed": s}))
        alone.append((learner, learner.train(env, 800, eval_envs=evals)))
    together = FastDQN.for_envs(envs(0)[0], [cfg.model_copy(update={"seed": s}) for s in range(3)])
    jobs = []
    for s, learner in enumerate(together):
        env, evals = envs(s)
        jobs.append(TrainJob(learner, env, 800, evals))
    logs = FastDQN.train_together(jobs)
    for s, (learner, log) in enumerate(alone):
        assert np.array_equal(learner.batch.params[0], together[s].batch.params[s])
        assert log.rows == logs[s].rows and log.episodes == logs[s].episodes
        assert together[s].step == learner.step == 800


def test_save_load_restores_the_learner(family, tmp_path):
    params = family.params(family.default_params)
    cfg = DQNConfig(learning_starts=100, seed=5)
    a = FastDQN.for_env(family.make(params, 1), cfg)
    a.train(family.make(params, 1), 300)
    a.save(tmp_path / "a.pt")
    b = FastDQN.for_env(family.make(params, 1), cfg.model_copy(update={"seed": 99}))
    b.load(tmp_path / "a.pt")
    assert b.step == 300 and b.epsilon == a.epsilon
    assert np.array_equal(a.batch.params, b.batch.params)
    assert np.array_equal(a.batch.adam.v, b.batch.adam.v)
    obs = np.random.default_rng(0).normal(size=(5, 8)).astype(np.float32)
    assert np.array_equal(a.act(obs), b.act(obs))
    net = a.network()  # the same network as a torch module
    assert np.array_equal(net(torch.from_numpy(obs)).argmax(1).numpy(), a.act(obs))


def test_full_checkpoint_continues_exactly(family, tmp_path):
    """Memory, generators and the running episode: training goes on as if never stopped."""
    params = family.params(family.default_params)

    def make(seed):
        return family.make(params, seed)

    cfg = DQNConfig(learning_starts=100, seed=2, eval_every=250)
    a = FastDQN.for_env(make(0), cfg)
    env_a = RecordingEnv(make(1), 1)
    a.train(env_a, 300)
    a.save(tmp_path / "a.pt", include_memory=True)
    rebuilt = RecordingEnv.rebuild(make, env_a.snapshot())
    b = FastDQN.for_env(make(0), cfg)
    b.load(tmp_path / "a.pt")
    log_a = a.train(env_a, 200, eval_envs=[make(9)])
    log_b = b.train(rebuilt, 200, eval_envs=[make(9)])
    assert np.array_equal(a.batch.params, b.batch.params)
    assert log_a.rows == log_b.rows and log_a.episodes == log_b.episodes


def test_replay_memory_preallocated_and_small():
    memory = BatchReplay(1, 1_000_000, 8)
    assert memory.nbytes <= 100_000_000
    small = BatchReplay(2, 3, 2)
    rows = np.array([0, 1])
    for t in range(5):  # wraps around: FIFO keeps the last 3 of each run
        obs = np.full((2, 2), t, dtype=np.float32) + np.array([[0], [10]], dtype=np.float32)
        small.add(rows, obs, np.array([t, t]), np.array([t, -t]), obs + 1, np.array([0, 1]))
    assert small.size.tolist() == [3, 3] and small.pos.tolist() == [2, 2]
    assert sorted(small.obs[1, :, 0].tolist()) == [12.0, 13.0, 14.0]
    pair, a, r, d = small.sample(rows, np.array([[0, 1], [2, 2]]))
    assert pair.shape == (2, 4, 3) and (pair[..., -1] == 1).all()
    assert np.array_equal(pair[1, 2:, :2], small.next_obs[1, [2, 2]])
    assert a[0].tolist() == [3, 4]
    assert r[1].tolist() == [-2.0, -2.0] and d[1].tolist() == [1.0, 1.0]


def test_parallel_evaluation_gives_the_lock_step_results(family):
    params = family.params({"gravity": -8.0, "wind_power": 3.0, "turbulence_power": 0.2})
    learner = FastDQN.for_env(family.make(params, 0), DQNConfig(seed=1))
    one = run_episodes(learner.act, [family.make(params, 10 + i) for i in range(3)], 2)
    two = run_episodes_parallel(
        learner.act, [family.make(params, 10 + i) for i in range(3)], 2, workers=2
    )
    assert np.array_equal(one[0], two[0]) and np.array_equal(one[1], two[1])


def test_batched_configs_must_agree(family):
    env = family.make(family.params(family.default_params), 0)
    with pytest.raises(ValueError, match="lr"):
        FastDQN.for_envs(env, [DQNConfig(), DQNConfig(lr=0.1)])
