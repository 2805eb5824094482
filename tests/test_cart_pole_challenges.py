"""The challenge variants of CartPole (envs/cart_pole_challenges.py): what each is made of,
beyond the documented shares (tests/test_challenges.py checks those)."""

import gymnasium as gym
import numpy as np
import pytest
from challenge_checks import island_row, target_test_set

from acl_llm.envs import get_family
from acl_llm.envs.cart_pole import CartPolePhysics, CartPoleSlot
from acl_llm.envs.cart_pole_challenges import SHUFFLE, lqr_gain
from acl_llm.envs.solvability import grid, reaches_goal
from acl_llm.runner.experiment.presets import challenges, resolve

SEEDS = [0, 1, 2, 3, 4]


def test_every_kind_but_forgetting_has_a_cart_pole_challenge_and_its_preset():
    names = challenges("cart-pole")
    kinds = {get_family(n).challenge.kind for n in names}
    assert kinds == {"infeasible", "trivial", "target", "rugged"}
    for name in names:
        family = get_family(name)
        assert family.challenge.goal == "survive" and family.challenge.base == "cart-pole"
        assert resolve(name).env == name
        assert resolve(name).dqn == resolve("cart-pole").dqn
        assert isinstance(family.make(family.default(), seed=0), CartPoleSlot)


def test_success_is_keeping_the_pole_up_to_the_limit():
    family = get_family("cart-pole-target")
    upright = family.params({"gravity": 9.8, "length": 0.5})
    expert = family.challenge.experts(upright)[0]
    assert reaches_goal(family, upright, expert, SEEDS)
    # always pushing right ends every episode early: a failure, not a goal reached
    assert not reaches_goal(family, upright, lambda obs: 1, SEEDS)


def test_the_shuffle_has_no_skill_and_the_regulator_follows_the_physics():
    family = get_family("cart-pole-trivial")
    policy = family.challenge.trivial(family.default())
    obs = np.zeros(4, dtype=np.float32)
    assert [policy(obs) for _ in range(8)] == list(SHUFFLE) * 2
    short = lqr_gain(CartPolePhysics(length=0.1, force_mag=10.0, gravity=9.8), (1, 1, 10, 1))
    long = lqr_gain(CartPolePhysics(length=1.0, force_mag=10.0, gravity=9.8), (1, 1, 10, 1))
    assert short.shape == (4,) and not np.allclose(short, long)
    # a pole leaning right is caught by pushing right, whatever its length
    lean = np.array([0.0, 0.0, 0.05, 0.0])
    assert -(short @ lean) > 0 and -(long @ lean) > 0


def test_the_hanging_pole_needs_no_skill_and_the_upright_one_does():
    family = get_family("cart-pole-trivial")
    hanging = family.params({"gravity": -5.0, "length": 0.8})
    upright = family.params({"gravity": 2.0, "length": 0.8})
    shuffle = family.challenge.trivial
    assert reaches_goal(family, hanging, shuffle(hanging), SEEDS)
    assert not reaches_goal(family, upright, shuffle(upright), SEEDS)
    assert any(reaches_goal(family, upright, e, SEEDS) for e in family.challenge.experts(upright))


def test_weak_pushes_cannot_hold_the_pole_under_strong_gravity():
    family = get_family("cart-pole-infeasible")
    weak = family.params({"force_mag": 0.2, "gravity": 25.0})
    strong = family.params({"force_mag": 1.5, "gravity": 5.0})
    assert not any(reaches_goal(family, weak, e, SEEDS) for e in family.challenge.experts(weak))
    assert any(reaches_goal(family, strong, e, SEEDS) for e in family.challenge.experts(strong))


def test_the_rugged_map_has_hard_islands_inside_easy_land():
    family = get_family("cart-pole-rugged")
    # along v = 0.3, u = 0 is trivial, the island at u = 0.25 is not, u = 0.5 is again
    trivial, expert = island_row(family, SEEDS)
    assert trivial == [True, False, True] and expert == [True, True, True]
    env = family.make(family.params({"u": 0.25, "v": 0.3}), seed=0)
    # the island's centre plays gymnasium's physics
    assert (env.unwrapped.length, env.unwrapped.gravity) == (pytest.approx(0.5), 9.8)


def test_the_target_test_set_lies_in_the_target_region_and_training_spans_the_space():
    family = get_family("cart-pole-target")
    region = target_test_set(family)
    low, high = family.space.bounds()
    assert (low.tolist(), high.tolist()) == ([-9.8, 0.1], [9.8, 1.0])
    assert all(
        region[n][0] > lo or region[n][1] < hi
        for n, lo, hi in zip(family.space.names, low, high, strict=True)
    )
    assert len(grid(family, 3, region)) == 9


def test_reparametrize_moves_a_challenge_env_to_other_physics():
    family = get_family("cart-pole-trivial")
    env = family.make(family.params({"gravity": -9.8, "length": 1.0}), seed=0)
    family.switch(env, family.params({"gravity": 2.0, "length": 0.3}), seed=1)
    assert (env.unwrapped.gravity, env.unwrapped.length, env.unwrapped.force_mag) == (
        2.0,
        0.3,
        10.0,
    )
    reference = gym.make("CartPole-v1")
    family.reparametrize(reference, family.params({"gravity": 2.0, "length": 0.3}))
    assert reference.unwrapped.polemass_length == pytest.approx(0.03)
