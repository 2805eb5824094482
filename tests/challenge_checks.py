"""Checks shared by the challenge variants' tests (tests/test_challenges.py for
MountainCar's, tests/test_cart_pole_challenges.py for CartPole's)."""

from __future__ import annotations

from collections.abc import Sequence

from acl_llm.envs import EnvFamily
from acl_llm.envs.challenge import Region
from acl_llm.envs.solvability import reaches_goal


def island_row(family: EnvFamily, seeds: Sequence[int]) -> tuple[list[bool], list[bool]]:
    """Along v = 0.3 of a rugged challenge, at u = 0, 0.25 (the first island's centre) and
    0.5: whether its trivial policy succeeds there in every episode, and whether an
    expert does."""
    challenge = family.challenge
    assert challenge is not None and challenge.kind == "rugged"
    row = [family.params({"u": u, "v": 0.3}) for u in (0.0, 0.25, 0.5)]
    trivial = [reaches_goal(family, p, challenge.trivial(p), seeds) for p in row]
    expert = [any(reaches_goal(family, p, e, seeds) for e in challenge.experts(p)) for p in row]
    return trivial, expert


def target_test_set(family: EnvFamily) -> Region:
    """Check that a target challenge's test set is the same for the same seed and lies in
    the target region; the region."""
    assert family.challenge is not None and family.challenge.target is not None
    region = family.challenge.target
    tests = family.test_set(20, seed=3)
    assert tests == family.test_set(20, seed=3)
    for params in tests:
        for name, (low, high) in region.items():
            assert low <= getattr(params, name) <= high
    return region
