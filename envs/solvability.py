"""The solvability map of a challenge (`envs.challenge`): scripted policies on a grid.

A point is *solvable* when one of the challenge's expert policies succeeds in every
episode, and *trivial* when its trivial policy does. An episode succeeds as the
challenge's `Challenge.goal` says: ``reach`` (MountainCar), it terminates before its time
limit; ``survive`` (CartPole), it runs to the time limit without terminating. Grid
points are cell centres, so each stands for the same share of the space and the shares
estimate shares of the space.
"""

from __future__ import annotations

import itertools
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from .challenge import Policy, Region
from .family import EnvFamily, EnvParams


def grid(family: EnvFamily, n: int, region: Region | None = None) -> list[EnvParams]:
    """``n`` points per parameter at the cell centres of ``region`` (default: the whole
    space), every combination, the first parameter varying slowest."""
    space = family.space
    box = family.region_box(region) if region is not None else space.bounds()
    centres = (np.arange(n) + 0.5) / n
    return [
        family.params(space.from_unit(np.array(unit), box))
        for unit in itertools.product(centres, repeat=len(space.specs))
    ]


def reaches_goal(
    family: EnvFamily, params: EnvParams, policy: Policy, seeds: Sequence[int]
) -> bool:
    """True when ``policy`` succeeds in every episode (one per seed): for a ``reach`` goal
    (the default, and a family that is no challenge) the episode terminates before the
    family's time limit truncates it; for ``survive`` it is truncated, never terminated."""
    survive = family.challenge is not None and family.challenge.goal == "survive"
    env = family.make(params, seeds[0])
    try:
        for seed in seeds:
            obs, _ = env.reset(seed=seed)
            while True:
                obs, _, terminated, truncated, _ = env.step(policy(obs))
                if terminated:
                    if survive:
                        return False
                    break
                if truncated:
                    if not survive:
                        return False
                    break
        return True
    finally:
        env.close()


def _point(family: EnvFamily, params: EnvParams, seeds: Sequence[int]) -> dict[str, Any]:
    challenge = family.challenge
    assert challenge is not None
    solvable = any(reaches_goal(family, params, p, seeds) for p in challenge.experts(params))
    trivial = solvable and reaches_goal(family, params, challenge.trivial(params), seeds)
    return {"params": params.as_dict(), "solvable": solvable, "trivial": trivial}


def solvability(family: EnvFamily, n: int = 5, episodes: int = 3, seed: int = 0) -> dict[str, Any]:
    """The solvability map of a challenge on an ``n``-point-per-parameter grid, each point
    played for ``episodes`` episodes from seeds derived from ``seed``: the points, the
    shares of the space that are solvable and trivial, and (for a challenge with a
    target) the same shares on a grid over the target region."""
    if family.challenge is None:
        raise ValueError(f"env family {family.name!r} is not a challenge")
    seeds = [int(s) for s in np.random.SeedSequence(seed).generate_state(episodes)]
    points = [_point(family, p, seeds) for p in grid(family, n)]
    result: dict[str, Any] = {
        "family": family.name,
        "kind": family.challenge.kind,
        "grid": n,
        "episodes": episodes,
        "seed": seed,
        **_shares(points, ""),
        "points": points,
    }
    if family.challenge.target is not None:
        target = [_point(family, p, seeds) for p in grid(family, n, family.challenge.target)]
        result.update(_shares(target, "target_"))
        result["target_points"] = target
    return result


def _shares(points: Sequence[Mapping[str, Any]], prefix: str) -> dict[str, float]:
    return {f"{prefix}{k}": float(np.mean([p[k] for p in points])) for k in ("solvable", "trivial")}


def outside(
    measured: Mapping[str, Any], documented: Mapping[str, tuple[float, float]]
) -> list[str]:
    """The documented shares that ``measured`` (a `solvability` result) falls outside of,
    as ``name measured not in [low, high]``; empty when all hold."""
    return [
        f"{key} {measured[key]:.3f} not in [{low:g}, {high:g}]"
        for key, (low, high) in documented.items()
        if not low <= measured[key] <= high
    ]


#: `map_text`'s mark of a point: unsolvable, solvable by the expert only, trivial.
MARKS = {(False, False): ".", (True, False): "X", (True, True): "t"}


def map_text(points: Sequence[Mapping[str, Any]], n: int) -> list[str]:
    """A 2-parameter map as text, a line per value of the first parameter (from its low
    end), a character per value of the second: `MARKS`."""
    if len(points) != n * n:
        raise ValueError(f"a map of {len(points)} points is not an {n} x {n} grid")
    marks = [MARKS[(bool(p["solvable"]), bool(p["trivial"]))] for p in points]
    return ["".join(marks[i * n : (i + 1) * n]) for i in range(n)]
