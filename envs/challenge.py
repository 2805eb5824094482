"""Challenge variants of an env family: what they vary and what was measured of them.

A challenge is a family variant built to stress teachers (in the spirit of TeachMyAgent's
unit tests): other bounds (a space mostly infeasible, or mostly trivial), a target test
set (a hard region while training draws from the whole space), a non-monotone mapping
from parameters to physics (hard islands inside easy regions), or halves of the space
that undo each other (forgetting). It is an `EnvFamily` like any other (registered as an
``acl_llm.envs`` entry point) whose `EnvFamily.challenge` holds what this module needs.

`envs.solvability` measures a challenge instead of assuming it: scripted policies that know
the parameters (experts, and a trivial policy with no skill) play a grid over the space.

A family's variants are made alike (`envs.variants.Variants`); the pieces they share that
need no family (`bounded` fields, the rugged variants' `island` map) are here.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
from pydantic import BaseModel, Field

#: A scripted policy: observation -> action.
Policy = Callable[[np.ndarray], int]
#: The kinds of challenge (TeachMyAgent's names where they exist).
Kind = Literal["infeasible", "trivial", "target", "rugged", "forgetting"]
#: The shares `solvability` measures, in the order reports show them.
SHARES = ("solvable", "trivial", "target_solvable", "target_trivial")
#: A region of the space: parameter name -> (lowest, highest) value.
Region = Mapping[str, tuple[float, float]]
#: What a successful episode is: the goal reached (it terminates before the time limit,
#: MountainCar's flag) or the limit survived (truncated, never terminated: CartPole's pole
#: kept up).
Goal = Literal["reach", "survive"]


@dataclass(frozen=True)
class Challenge:
    """What makes a family a challenge, and its documented measurements.

    Attributes:
        kind: which stress it puts on a teacher.
        base: the family it varies (its physics).
        summary: one line for ``runner list`` and the docs.
        experts: params -> the scripted expert policies for those parameters; a point
            is solvable when one of them succeeds (`goal`) in every episode.
        trivial: params -> a policy with no skill (e.g. always push right); called once
            per grid point, so a policy may keep a state (a step count) of its own.
        target: the region the test set (and validation set) is drawn from; None: the
            whole space.
        documented: measured share -> the range `solvability.solvability` falls in on the test's
            small grid and on the documented calibration grid (docs/challenges.md);
            keys among ``solvable``, ``trivial``, ``target_solvable``, ``target_trivial``.
        goal: what an episode must do to succeed (`Goal`).
    """

    kind: Kind
    base: str
    summary: str
    experts: Callable[[BaseModel], Sequence[Policy]]
    trivial: Callable[[BaseModel], Policy]
    target: Region | None = None
    documented: Mapping[str, tuple[float, float]] = field(default_factory=dict)
    goal: Goal = "reach"


def bounded(low: float, high: float, description: str, unit: str, harder: str) -> Any:
    """A parameter's field in ``[low, high]`` (``harder``: ``up`` or ``down``, the way
    the task gets harder; `envs.space` reads it and ``unit``)."""
    return Field(
        ge=low,
        le=high,
        description=description,
        json_schema_extra={"unit": unit, "harder": harder},
    )


#: Hard islands of the rugged variants: centres in the unit square of (u, v), and their
#: width.
ISLANDS = ((0.25, 0.3), (0.7, 0.25), (0.35, 0.75), (0.8, 0.7))
ISLAND_WIDTH = 0.09


def island(u: float, v: float) -> float:
    """How far (u, v) lies inside a hard island of the rugged variants: 1 at a centre,
    falling as a Gaussian of width `ISLAND_WIDTH` (the nearest island's)."""
    distance2 = ((np.array(ISLANDS) - np.array([u, v])) ** 2).sum(axis=1)
    return float(np.exp(-distance2 / (2 * ISLAND_WIDTH**2)).max())
