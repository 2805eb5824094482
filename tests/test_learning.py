"""The learner learns: on default LunarLander (gravity -10, no wind) 20,000 steps of
Double DQN lift the greedy return far above a random policy's on the same episodes.

Measured when this test was written (3 seeds): trained -55, -87 and -5 against a random
policy's -210 on the same 10 seeded episodes. The test asks for a rise of at least 80.
"""

import numpy as np
import pytest

from acl_llm.learners import DoubleDQN, DQNConfig, run_episodes

STEPS = 20_000
MIN_RISE = 80.0


@pytest.mark.slow
def test_double_dqn_beats_a_random_policy(family):
    params = family.params(family.default_params)
    env = family.make(params, seed=1)
    config = DQNConfig(eval_every=10**9, eps_decay=0.9997, target_update_every=500, seed=1)
    learner = DoubleDQN.for_env(env, config)
    learner.train(env, STEPS)
    assert learner.step == STEPS and len(learner.memory) == STEPS

    def episodes():
        return [family.make(params, seed=1000 + i) for i in range(10)]

    trained, _ = run_episodes(learner.act, episodes())
    rng = np.random.default_rng(0)
    random, _ = run_episodes(lambda obs: rng.integers(0, 4, size=len(obs)), episodes())
    print(f"trained {trained.mean():.1f}, random {random.mean():.1f}")
    assert trained.mean() > random.mean() + MIN_RISE


def test_weights_memory_and_epsilon_carry_over_between_environments(family):
    a = family.make(family.params(family.default_params), seed=0)
    b = family.make(
        family.params({"gravity": -4.0, "wind_power": 10.0, "turbulence_power": 1.0}), seed=0
    )
    config = DQNConfig(learning_starts=100, eval_every=10**9, buffer_size=5000)
    learner = DoubleDQN.for_env(a, config)
    learner.train(a, 300)
    weights = [p.detach().clone() for p in learner.q.parameters()]
    eps, size = learner.epsilon, len(learner.memory)
    learner.train(b, 1)
    assert len(learner.memory) == size + 1 and learner.step == 301
    assert learner.epsilon == pytest.approx(eps * config.eps_decay)
    moved = [
        (p - w).abs().max().item() for p, w in zip(learner.q.parameters(), weights, strict=True)
    ]
    assert max(moved) < 0.05  # one update on from where it was, not a fresh network


def test_save_and_load_round_trip(family, tmp_path):
    env = family.make(family.params(family.default_params), seed=0)
    learner = DoubleDQN.for_env(env, DQNConfig(learning_starts=50, eval_every=10**9))
    learner.train(env, 200)
    learner.save(tmp_path / "m.pt", include_memory=True)
    other = DoubleDQN.for_env(env, DQNConfig(learning_starts=50, eval_every=10**9, seed=9))
    other.load(tmp_path / "m.pt")
    obs = np.random.default_rng(0).normal(size=(16, 8)).astype(np.float32)
    assert np.array_equal(learner.act(obs), other.act(obs))
    assert other.step == 200 and other.epsilon == learner.epsilon
    assert len(other.memory) == 200


def test_replay_memory_of_a_million_transitions_fits_in_100_mb():
    from acl_llm.learners import ReplayMemory

    assert ReplayMemory(1_000_000, 8).nbytes <= 100 * 2**20
