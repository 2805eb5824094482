"""The vectorized CartPole against gymnasium's CartPole-v1: the same actions, the same
episodes, to the last bit (states, observations, rewards, endings); the family."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from acl_llm.envs import get_family
from acl_llm.envs.cart_pole import CartPolePhysics, CartPoleSlot, CartPoleVector, set_physics
from acl_llm.envs.vector import gather, slot_of
from acl_llm.runner.experiment.presets import resolve

FAMILY = get_family("cart-pole")
#: (length, force_mag, gravity): default, short and weak, long and strong on a light
#: planet, the shortest pole pushed hard.
PHYSICS = [(0.5, 10.0, 9.8), (0.2, 4.0, 9.8), (1.0, 15.0, 3.0), (0.1, 15.0, 9.8)]


def _physics(i: int) -> CartPolePhysics:
    length, force_mag, gravity = PHYSICS[i % len(PHYSICS)]
    return CartPolePhysics(length=length, force_mag=force_mag, gravity=gravity)


def _gym(physics: CartPolePhysics, seed: int) -> gym.Env:
    env = gym.make("CartPole-v1")
    set_physics(env, physics)
    env.reset(seed=seed)
    return env


def _action(obs: np.ndarray, rng: np.random.Generator) -> int:
    """Mostly push the way the pole falls (episodes of all lengths), sometimes at random."""
    if rng.random() < 0.2:
        return int(rng.integers(2))
    return int(obs[2] + 0.5 * obs[3] > 0)


def test_k_copies_step_as_gymnasium_exactly_with_their_own_physics_and_seeds():
    k, steps = 8, 2_500
    refs = [_gym(_physics(i), seed=100 + i) for i in range(k)]
    vec = CartPoleVector(k)
    for i in range(k):
        vec.set_params(i, _physics(i))
        vec.rngs[i] = gym.utils.seeding.np_random(100 + i)[0]
    obs_ref = np.stack([e.reset(seed=100 + i)[0] for i, e in enumerate(refs)])
    obs = np.stack([vec.reset(i) for i in range(k)])
    np.testing.assert_array_equal(obs, obs_ref)
    rng = np.random.default_rng(0)
    rows = np.arange(k)
    outcomes = {"terminated": 0, "truncated": 0}
    for _ in range(steps):
        actions = np.array([_action(o, rng) for o in obs_ref])
        results = [e.step(int(a)) for e, a in zip(refs, actions, strict=True)]
        obs, reward, term, trunc = vec.step(rows, actions)
        obs_ref = np.stack([r[0] for r in results])
        states = np.array([e.unwrapped.state for e in refs], dtype=np.float64)
        np.testing.assert_array_equal(vec.state, states)  # exact, not merely close
        np.testing.assert_array_equal(obs, obs_ref)
        np.testing.assert_array_equal(reward, [r[1] for r in results])
        np.testing.assert_array_equal(term, [r[2] for r in results])
        np.testing.assert_array_equal(trunc, [r[3] for r in results])
        for i in np.flatnonzero(term | trunc).tolist():
            outcomes["terminated" if term[i] else "truncated"] += 1
            obs_ref[i] = refs[i].reset()[0]
            np.testing.assert_array_equal(vec.reset(i), obs_ref[i])
    assert outcomes["terminated"] > 20 and outcomes["truncated"] > 5  # both endings played


def test_a_slot_is_gymnasiums_env_alone_and_inside_a_batch():
    params = FAMILY.params({"length": 0.3, "force_mag": 8.0})
    physics = CartPolePhysics(length=0.3, force_mag=8.0, gravity=9.8)
    slots = [FAMILY.make(params, seed=s) for s in range(3)]
    refs = [_gym(physics, seed=s) for s in range(3)]
    assert all(isinstance(s, CartPoleSlot) and slot_of(s) is s for s in slots)
    obs_ref = [e.reset()[0] for e in refs]
    for s, o in zip(slots, obs_ref, strict=True):
        np.testing.assert_array_equal(s.reset()[0], o)
    rng = np.random.default_rng(1)

    def play(n: int, batch: bool) -> None:
        for _ in range(n):
            actions = [_action(o, rng) for o in obs_ref]
            if batch:
                got = slots[0].vector.step(np.arange(3), np.array(actions))
                mine = [(got[0][i], got[1][i], got[2][i], got[3][i]) for i in range(3)]
            else:
                mine = [s.step(a)[:4] for s, a in zip(slots, actions, strict=True)]
            for i, (e, a) in enumerate(zip(refs, actions, strict=True)):
                o, r, term, trunc, _ = e.step(a)
                np.testing.assert_array_equal(mine[i][0], o)
                assert (mine[i][1], bool(mine[i][2]), bool(mine[i][3])) == (r, term, trunc)
                if term or trunc:
                    obs_ref[i] = e.reset()[0]
                    np.testing.assert_array_equal(slots[i].reset()[0], obs_ref[i])
                else:
                    obs_ref[i] = o

    play(300, batch=False)
    batch = gather(slots)
    assert all(s.vector is batch and s.row == i for i, s in enumerate(slots))
    play(600, batch=True)
    batch.adopt(FAMILY.make(params, seed=9), 1)  # slot 1 moves to a vector of its own
    assert slots[1].vector is not batch
    play(300, batch=False)


def test_the_family_sets_length_and_force_in_place_and_keeps_gravity():
    env = FAMILY.make(FAMILY.default(), seed=0)
    inner = env.unwrapped
    assert (inner.length, inner.force_mag, inner.gravity) == (0.5, 10.0, 9.8)  # gymnasium's
    assert FAMILY.switch(env, FAMILY.params({"length": 0.2, "force_mag": 5.0}), seed=1) is env
    assert (inner.length, inner.force_mag, inner.gravity) == (0.2, 5.0, 9.8)
    assert FAMILY.space["length"].harder == "down" and FAMILY.space["force_mag"].harder == "down"
    reference = gym.make("CartPole-v1")
    FAMILY.reparametrize(reference, FAMILY.params({"length": 0.2, "force_mag": 5.0}))
    assert reference.unwrapped.polemass_length == pytest.approx(0.02)
    with pytest.raises(TypeError, match="not a CartPole"):
        FAMILY.reparametrize(gym.make("MountainCar-v0"), FAMILY.default())
    with pytest.raises(gym.error.ResetNeeded):
        CartPoleSlot(CartPolePhysics(length=0.5, force_mag=10.0, gravity=9.8)).step(1)
    assert resolve("cart-pole").env == "cart-pole"
    assert resolve("cart-pole-smoke").env == "cart-pole"
