"""Challenge variants (envs/challenge.py, envs/mountain_car_challenges.py,
envs/cart_pole_challenges.py): each one's solvability on a small grid lies in its
documented range (docs/challenges.md)."""

import pytest
from challenge_checks import island_row, target_test_set

from acl_llm.envs import FAMILIES, get_family
from acl_llm.envs.solvability import grid, outside, reaches_goal, solvability
from acl_llm.runner.cli import main
from acl_llm.runner.experiment.presets import resolve

CHALLENGES = [n for n in FAMILIES.names() if FAMILIES.get(n).challenge is not None]


def test_every_kind_has_a_mountain_car_challenge():
    kinds = {get_family(n).challenge.kind for n in CHALLENGES if n.startswith("mountain-car")}
    assert kinds == {"infeasible", "trivial", "target", "rugged", "forgetting"}


def small_grid_episodes(name: str) -> int:
    """Episodes a point of the tests' small grid: 3, and 10 where weak pushes must keep
    the pole up (cart-pole-infeasible): whether they can hold it depends on the start
    drawn, and 3 (or 5) lucky starts call much of that space solvable (docs/challenges.md).
    CartPole's other challenges hold their ranges with 3, at a third of the time."""
    challenge = get_family(name).challenge
    return 10 if (challenge.goal, challenge.kind) == ("survive", "infeasible") else 3


@pytest.mark.parametrize("name", CHALLENGES)
def test_solvable_share_on_a_small_grid_is_the_documented_one(name):
    family = get_family(name)
    found = solvability(family, n=4, episodes=small_grid_episodes(name), seed=0)
    assert set(family.challenge.documented) <= set(found)
    assert outside(found, family.challenge.documented) == []
    assert len(found["points"]) == 4 ** len(family.space.specs)
    # the preset of the same name trains on this family
    assert resolve(name).env == name


def test_the_infeasible_space_is_mostly_unsolvable_and_the_trivial_one_mostly_trivial():
    infeasible = get_family("mountain-car-infeasible").challenge.documented
    trivial = get_family("mountain-car-trivial").challenge.documented
    assert infeasible["solvable"][1] <= 0.5
    assert trivial["trivial"][0] >= 0.5


def test_the_rugged_map_has_hard_islands_inside_easy_land():
    # along v = 0.3, u = 0 is trivial, the island at u = 0.25 is not, u = 0.5 is again
    trivial, expert = island_row(get_family("mountain-car-rugged"), [0, 1, 2])
    assert trivial == [True, False, True] and expert == [True, True, True]


def test_the_target_test_set_lies_in_the_target_region_and_training_spans_the_space():
    family = get_family("mountain-car-target")
    region = target_test_set(family)
    base = get_family("mountain-car")
    assert family.space.bounds()[0].tolist() == base.space.bounds()[0].tolist()
    points = [(p.force, p.gravity) for p in grid(family, 2, region)]
    expected = [(f, g) for f in (0.0009, 0.0011) for g in (0.002625, 0.002875)]
    assert points == [pytest.approx(e) for e in expected]


def test_the_mirror_variant_swaps_the_controls_below_zero():
    family = get_family("mountain-car-mirror")
    env = family.make(family.params({"engine": -1.0, "gravity": 0.0025}), seed=0)
    assert env.unwrapped.force == pytest.approx(-0.003)
    family.switch(env, family.params({"engine": 0.5, "gravity": 0.002}), seed=0)
    assert (env.unwrapped.force, env.unwrapped.gravity) == (pytest.approx(0.0021), 0.002)
    env.close()
    # the trivial policy of one half fails on the other half
    left = family.params({"engine": -1.0, "gravity": 0.002})
    right = family.params({"engine": 1.0, "gravity": 0.002})
    policy = family.challenge.trivial(right)
    assert reaches_goal(family, right, policy, [0]) and not reaches_goal(family, left, policy, [0])


def test_runner_list_and_challenges_show_them(capsys):
    assert main(["list", "--quiet"]) == 0
    out = capsys.readouterr().out
    for name in CHALLENGES:
        assert f"env      {name}" in out and f"preset   {name}" in out
    assert "challenge (rugged)" in out
    assert main(["challenges", "mountain-car-trivial", "--grid", "2", "--episodes", "1"]) == 0
    assert "mountain-car-trivial" in capsys.readouterr().out
    assert main(["challenges", "mountain-car", "--quiet"]) == 2
