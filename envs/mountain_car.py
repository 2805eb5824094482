"""MountainCar-v0 (discrete actions) with the engine force and gravity as parameters."""

from __future__ import annotations

import gymnasium as gym
from pydantic import Field

from .family import EnvFamily, EnvParams

#: The attributes of gymnasium's MountainCarEnv that the parameters set.
_ATTRIBUTES = ("force", "gravity")


class MountainCarParams(EnvParams):
    """Parameters of MountainCar-v0. Gymnasium's defaults: force 0.001, gravity 0.0025.

    Bounds measured with the paper's Double DQN (README, "Environment families"): at the
    easy end (force 0.003, gravity 0.002) the engine alone nearly climbs the hill and it
    is learnt within one P_feedback of the ``mountain-car`` preset; at the hard end the
    car must rock back and forth many times and is rarely learnt from scratch.
    """

    force: float = Field(
        ge=0.0008,
        le=0.003,
        description="velocity the engine adds per step when pushing left or right",
        json_schema_extra={"unit": "velocity/step", "harder": "down"},
    )
    gravity: float = Field(
        ge=0.002,
        le=0.003,
        description="strength of the slope's pull back into the valley",
        json_schema_extra={"unit": "velocity/step", "harder": "up"},
    )


def build(params: EnvParams) -> gym.Env:
    env = gym.make("MountainCar-v0")
    reparametrize(env, params)
    return env


def reparametrize(env: gym.Env, params: EnvParams) -> None:
    """Set force and gravity on a built MountainCar; gymnasium's ``step`` reads both
    from the unwrapped env every step, so the change holds from the next step on (the
    runner calls this between episodes only)."""
    p = MountainCarParams.model_validate(params.model_dump())
    inner = env.unwrapped
    for name in _ATTRIBUTES:
        if not hasattr(inner, name):
            raise TypeError(f"{type(inner).__name__} has no attribute {name!r}: not a MountainCar")
        setattr(inner, name, getattr(p, name))


DESCRIPTION = """\
MountainCar (gymnasium MountainCar-v0, discrete actions). A car starts at rest at a
random position near the bottom of a valley (x between -0.6 and -0.4) and must reach the
flag on top of the right hill (x >= 0.5). Observations: 2 numbers (position x in
[-1.2, 0.6] and velocity in [-0.07, 0.07]). Actions: 3 (push left, do nothing, push
right). Each step the velocity changes by (action - 1) * force - cos(3 x) * gravity.
When the engine is weaker than the slope the car cannot drive straight up: it must rock
back and forth to build up speed. Reward: -1 every step until the flag is reached, so
the return is minus the number of steps taken; -200 means the flag was never reached.
An episode scoring -110 or more counts as solved.
An episode ends when the car reaches the flag, or after 200 steps."""

FAMILY = EnvFamily(
    name="mountain-car",
    params_model=MountainCarParams,
    build=build,
    description=DESCRIPTION,
    solved_return=-110.0,
    low_return=-180.0,  # the flag reached in fewer than about one episode in ten
    default_params={"force": 0.001, "gravity": 0.0025},
    reparametrize=reparametrize,
)
