"""Challenge variants of CartPole (`envs.challenge`), calibrated in docs/challenges.md.

Each variant maps its own parameters onto CartPole's physics (`cart_pole.CartPolePhysics`:
half the pole's length, the force of a push, gravity). An episode succeeds when the pole
stays up for the whole 500-step limit (the ``survive`` goal). Gravity below 0 pulls the
pole upwards: the upright pole is then stable, as a pendulum hanging under its pivot, and
stays up without skill unless the pushes themselves shake it over.

The scripted experts know the physics: each is a linear-quadratic regulator of the
model linearized about the upright pole (gymnasium's equations, its euler step of
0.02 s), turned into pushes by the sign of the force it asks for; two weightings of the
state (one holds the angle hard, one also the cart's position). The trivial policy has
no skill: it shuffles the cart in place, pushing left, right, right, left, and again.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from pydantic import BaseModel

from .cart_pole import FAMILY, MASSCART, MASSPOLE, TAU, CartPolePhysics, CartPoleSlot, set_physics
from .challenge import ISLANDS, Policy, bounded, island
from .family import EnvParams
from .variants import Variants

#: params -> the physics they play.
Physics = Callable[[BaseModel], CartPolePhysics]
#: The experts' state weights (cart position, cart velocity, angle, angular velocity);
#: the force's weight is `_FORCE_WEIGHT`.
WEIGHTS = ((0.1, 0.1, 10.0, 1.0), (1.0, 1.0, 10.0, 1.0))
_FORCE_WEIGHT = 1e-3
#: The least gravity the regulator's model assumes: at 0 the cart's position and the
#: pole's angle, moved by the one force alike, cannot both be held, and the regulator
#: has no solution; the expert of a weaker gravity is that of this one.
MIN_MODEL_GRAVITY = 0.5
#: The trivial policy's pushes, repeated: the cart's velocity and the pole's spin they
#: add cancel over the four.
SHUFFLE = (0, 1, 1, 0)


def lqr_gain(physics: CartPolePhysics, weights: Sequence[float]) -> np.ndarray:
    """The gain ``K`` of the discrete LQR (force = -K state) of CartPole linearized about
    the upright pole, with gymnasium's euler step (gravity at least `MIN_MODEL_GRAVITY`
    in size)."""
    from scipy.linalg import solve_discrete_are

    total = MASSPOLE + MASSCART
    length, gravity = physics.length, physics.gravity
    if abs(gravity) < MIN_MODEL_GRAVITY:  # no regulator holds both without gravity
        gravity = MIN_MODEL_GRAVITY if gravity >= 0 else -MIN_MODEL_GRAVITY
    denominator = length * (4.0 / 3.0 - MASSPOLE / total)
    theta_theta = gravity / denominator  # angular acceleration per radian of lean
    theta_force = -1.0 / (total * denominator)  # and per newton of push
    x_theta = -MASSPOLE * length * theta_theta / total
    x_force = (1.0 - MASSPOLE * length * theta_force) / total
    a = np.eye(4) + TAU * np.array(
        [[0, 1, 0, 0], [0, 0, x_theta, 0], [0, 0, 0, 1], [0, 0, theta_theta, 0]]
    )
    b = TAU * np.array([[0.0], [x_force], [0.0], [theta_force]])
    q, r = np.diag(weights), np.array([[_FORCE_WEIGHT]])
    p = solve_discrete_are(a, b, q, r)
    gain: np.ndarray = np.linalg.solve(r + b.T @ p @ b, b.T @ p @ a)[0]
    return gain


def _regulator(gain: np.ndarray, sign: float) -> Policy:
    """Push the way the regulator's force points (``sign`` -1: the controls are mirrored)."""

    def act(obs: np.ndarray) -> int:
        force = -float(gain @ obs.astype(np.float64)) * sign
        return int(force > 0.0)

    return act


def _experts(physics: Physics) -> Callable[[BaseModel], Sequence[Policy]]:
    def experts(params: BaseModel) -> Sequence[Policy]:
        played = physics(params)
        sign = float(np.sign(played.force_mag) or 1.0)
        return tuple(_regulator(lqr_gain(played, w), sign) for w in WEIGHTS)

    return experts


def _shuffle() -> Policy:
    step = [0]

    def act(obs: np.ndarray) -> int:
        action = SHUFFLE[step[0] % len(SHUFFLE)]
        step[0] += 1
        return action

    return act


def _trivial(physics: Physics) -> Callable[[BaseModel], Policy]:
    return lambda params: _shuffle()  # the same shuffle whatever the physics


#: CartPole's challenge variants: the pole kept up for the whole episode succeeds.
_VARIANTS = Variants(
    base=FAMILY,
    make=CartPoleSlot,
    apply=set_physics,
    experts=_experts,
    trivial=_trivial,
    goal="survive",
)


def _physics(length: float | None = None, force_mag: float | None = None) -> Physics:
    """Physics from the parameters named ``length``, ``force_mag`` and ``gravity``, a
    given number standing in for one the variant leaves fixed."""

    def physics(params: BaseModel) -> CartPolePhysics:
        values = params.model_dump()
        return CartPolePhysics(
            length=values["length"] if length is None else length,
            force_mag=values["force_mag"] if force_mag is None else force_mag,
            gravity=values["gravity"],
        )

    return physics


def _length(low: float, high: float) -> Any:
    return bounded(
        low, high, "half the pole's length: a shorter pole falls (or swings) faster", "m", "down"
    )


def _force(low: float, high: float) -> Any:
    return bounded(
        low, high, "force of one push of the cart, to the left or to the right", "N", "down"
    )


def _gravity(low: float, high: float) -> Any:
    description = "pull on the pole, downwards above 0; below 0 it pulls the pole upright"
    return bounded(low, high, description, "m/s^2", "up")


class InfeasibleParams(EnvParams):
    """Mostly infeasible: weak pushes against strong gravity (pole length 0.5)."""

    force_mag: float = _force(0.1, 1.5)
    gravity: float = _gravity(5.0, 30.0)


class TrivialParams(EnvParams):
    """Mostly trivial: gravity mostly below 0, where the upright pole is stable (push 10)."""

    gravity: float = _gravity(-9.8, 2.0)
    length: float = _length(0.3, 1.0)


class TargetParams(EnvParams):
    """Gravity from upside down to earth's; pole lengths of the ``cart-pole`` family."""

    gravity: float = _gravity(-9.8, 9.8)
    length: float = _length(0.1, 1.0)


class RuggedParams(EnvParams):
    """Rugged: (u, v) select the physics through a map with hard islands."""

    u: float = bounded(
        0.0, 1.0, "first coordinate of the task (the pole shortens slowly as u grows)", "", "up"
    )
    v: float = bounded(
        0.0, 1.0, "second coordinate of the task (gravity weakens slowly as v grows)", "", "up"
    )


def _rugged(params: BaseModel) -> CartPolePhysics:
    """Easy land (pole length 1 -> 0.7 along u, gravity -5 -> -3 along v: the pole hangs
    upright) with islands where the physics moves to gymnasium's (0.5, 9.8)."""
    values = params.model_dump()
    bump = island(values["u"], values["v"])
    length = 1.0 - 0.3 * values["u"]
    gravity = -5.0 + 2.0 * values["v"]
    return CartPolePhysics(
        length=length + (0.5 - length) * bump,
        force_mag=10.0,
        gravity=gravity + (9.8 - gravity) * bump,
    )


INFEASIBLE = _VARIANTS.variant(
    "cart-pole-infeasible",
    InfeasibleParams,
    _physics(length=0.5),
    "infeasible",
    "CartPole with force_mag [0.1, 1.5], gravity [5, 30]: mostly unsolvable",
    "In this variant most of the space is out of reach: a push too weak for the gravity "
    "cannot bring a leaning pole back, and no policy tried here keeps it up for 500 steps.",
    {"force_mag": 1.0, "gravity": 9.8},
    {"solvable": (0.3, 0.5), "trivial": (0.0, 0.05)},
)
TRIVIAL = _VARIANTS.variant(
    "cart-pole-trivial",
    TrivialParams,
    _physics(force_mag=10.0),
    "trivial",
    "CartPole with gravity [-9.8, 2], length [0.3, 1]: mostly trivial",
    "In this variant gravity is mostly below 0: it pulls the pole upright, so the pole "
    "stays up whatever the pushes, unless they shake it over.",
    {"gravity": 2.0, "length": 0.3},
    {"solvable": (0.95, 1.0), "trivial": (0.6, 0.9)},
)
TARGET = _VARIANTS.variant(
    "cart-pole-target",
    TargetParams,
    _physics(force_mag=10.0),
    "target",
    "CartPole with gravity [-9.8, 9.8], tested on short poles under gravity 7.35 to 9.8",
    "Training may use the whole space; the test environments are all short poles "
    "(length 0.1 to 0.325) under gravity 7.35 to 9.8, gymnasium's.",
    {"gravity": 9.8, "length": 0.5},
    {
        "solvable": (0.95, 1.0),
        "trivial": (0.3, 0.5),
        "target_solvable": (0.9, 1.0),
        "target_trivial": (0.0, 0.05),
    },
    target={"gravity": (7.35, 9.8), "length": (0.1, 0.325)},
)
RUGGED = _VARIANTS.variant(
    "cart-pole-rugged",
    RuggedParams,
    _rugged,
    "rugged",
    "CartPole through a non-monotone map: hard islands inside an easy space",
    "In this variant the task coordinates u and v map to the physics through a map that "
    "is not monotone: on most of the square gravity pulls the pole upright, but there "
    "are islands with gymnasium's physics, where the pole falls unless it is balanced.",
    {"u": ISLANDS[0][0], "v": ISLANDS[0][1]},
    {"solvable": (0.95, 1.0), "trivial": (0.65, 0.9)},
)
