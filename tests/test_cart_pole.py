"""The vectorized CartPole against gymnasium's CartPole-v1: the same actions, the same
episodes, to the last bit (states, observations, rewards, endings); the family."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from vector_checks import SlotMatch, step_as_gymnasium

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
    outcomes = step_as_gymnasium(vec, refs, [100 + i for i in range(k)], _action, steps)
    assert outcomes["terminated"] > 20 and outcomes["truncated"] > 5  # both endings played


def test_a_slot_is_gymnasiums_env_alone_and_inside_a_batch():
    params = FAMILY.params({"length": 0.3, "force_mag": 8.0})
    physics = CartPolePhysics(length=0.3, force_mag=8.0, gravity=9.8)
    slots = [FAMILY.make(params, seed=s) for s in range(3)]
    refs = [_gym(physics, seed=s) for s in range(3)]
    assert all(isinstance(s, CartPoleSlot) and slot_of(s) is s for s in slots)
    match = SlotMatch(slots, refs, _action, seed=1)
    match.play(300, batch=False)
    batch = gather(slots)
    assert all(s.vector is batch and s.row == i for i, s in enumerate(slots))
    match.play(600, batch=True)
    batch.adopt(FAMILY.make(params, seed=9), 1)  # slot 1 moves to a vector of its own
    assert slots[1].vector is not batch
    match.play(300, batch=False)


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
