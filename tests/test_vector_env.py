"""The vectorized MountainCar against gymnasium's: the same actions, the same episodes."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from vector_checks import SlotMatch, step_as_gymnasium

from acl_llm.envs import get_family
from acl_llm.envs.mountain_car import MountainCarSlot, MountainCarVector
from acl_llm.envs.vector import gather, slot_of

FAMILY = get_family("mountain-car")
#: (force, gravity): easy (the car drives up), default, hard (it must rock).
PARAMS = [(0.003, 0.002), (0.001, 0.0025), (0.0008, 0.003), (0.002, 0.0021)]


def _gym(force: float, gravity: float, seed: int) -> gym.Env:
    env = gym.make("MountainCar-v0")
    env.unwrapped.force, env.unwrapped.gravity = force, gravity
    env.reset(seed=seed)
    return env


def _action(obs: np.ndarray, rng: np.random.Generator) -> int:
    """Mostly push along the velocity (the car reaches the flag), sometimes at random."""
    if rng.random() < 0.3:
        return int(rng.integers(3))
    return 2 if obs[1] >= 0 else 0


def test_k_copies_step_as_gymnasium_with_their_own_params_and_seeds():
    k, steps = 8, 900
    refs = [_gym(*PARAMS[i % len(PARAMS)], seed=100 + i) for i in range(k)]
    vec = MountainCarVector(k)
    for i in range(k):
        force, gravity = PARAMS[i % len(PARAMS)]
        vec.set_params(i, FAMILY.params({"force": force, "gravity": gravity}))
        vec.rngs[i] = gym.utils.seeding.np_random(100 + i)[0]
    # the very first reset of both with the seed, then unseeded resets from each generator
    seeds = [100 + i for i in range(k)]
    outcomes = step_as_gymnasium(vec, refs, seeds, _action, steps, atol=(1e-12, 1e-7))
    assert outcomes["terminated"] > 5 and outcomes["truncated"] > 2  # both endings played


def test_a_slot_is_gymnasiums_env_alone_and_inside_a_batch():
    """A family env steps alone, then moved into a batch vector (stepped with the other
    copies), then back alone after being displaced: always as gymnasium's env."""
    params = FAMILY.params({"force": 0.003, "gravity": 0.002})
    slots = [FAMILY.make(params, seed=s) for s in range(3)]
    refs = [_gym(0.003, 0.002, seed=s) for s in range(3)]
    assert all(isinstance(s, MountainCarSlot) and slot_of(s) is s for s in slots)
    match = SlotMatch(slots, refs, _action, seed=1)
    match.play(60, batch=False)
    batch = gather(slots)
    assert all(s.vector is batch and s.row == i for i, s in enumerate(slots))
    match.play(150, batch=True)
    newcomer = FAMILY.make(params, seed=9)
    batch.adopt(newcomer, 1)  # slot 1 is displaced to a vector of its own
    assert slots[1].vector is not batch and newcomer.vector is batch
    match.play(150, batch=False)
    assert slots[0].actions_since_reset() == batch.actions_since_reset(0)


def test_reparametrize_and_generator_reach_the_copy():
    env = FAMILY.make(FAMILY.default(), seed=0)
    FAMILY.switch(env, FAMILY.params({"force": 0.002, "gravity": 0.003}), seed=1)
    assert (env.unwrapped.force, env.unwrapped.gravity) == (0.002, 0.003)
    state = env.unwrapped.np_random.bit_generator.state
    first = env.reset()[0]
    env.unwrapped.np_random.bit_generator.state = state
    np.testing.assert_array_equal(env.reset()[0], first)
    with pytest.raises(gym.error.ResetNeeded):
        MountainCarSlot(FAMILY.default()).step(1)


#: A point of each MountainCar challenge, the mirror's on its mirrored half (force < 0).
CHALLENGE_POINTS = [
    ("mountain-car-infeasible", {"force": 0.0012, "gravity": 0.0026}),
    ("mountain-car-trivial", {"force": 0.005, "gravity": 0.002}),
    ("mountain-car-target", {"force": 0.0009, "gravity": 0.0028}),
    ("mountain-car-rugged", {"u": 0.25, "v": 0.3}),
    ("mountain-car-mirror", {"engine": -0.8, "gravity": 0.0022}),
    ("mountain-car-mirror", {"engine": 0.6, "gravity": 0.0028}),
]


def test_the_challenge_variants_are_vectorized_copies_stepping_as_gymnasium():
    """The challenges build slots (batched learners step them in arrays): each plays its
    mapped physics as gymnasium's env does, alone and in one batch of all of them."""
    slots, refs = [], []
    for seed, (name, values) in enumerate(CHALLENGE_POINTS):
        family = get_family(name)
        slot = family.make(family.params(values), seed=seed)
        assert isinstance(slot, MountainCarSlot)
        refs.append(_gym(slot.force, slot.gravity, seed=seed))
        slots.append(slot)
    assert slots[4].force == pytest.approx(-0.0012 - 0.0018 * 0.8)  # mirrored engine
    match = SlotMatch(slots, refs, lambda obs, rng: int(rng.integers(3)), seed=2)
    match.play(100, batch=False)
    gather(slots)
    match.play(500, batch=True)
