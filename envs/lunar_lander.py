"""LunarLander-v3 with wind always on: gravity, wind power and turbulence power."""

from __future__ import annotations

import gymnasium as gym
from pydantic import Field

from .family import EnvFamily, EnvParams


class LunarLanderParams(EnvParams):
    """Parameters of a windy LunarLander-v3. Gymnasium asserts -12 < gravity < 0."""

    gravity: float = Field(
        gt=-12.0,
        lt=0.0,
        description="gravitational acceleration pulling the lander down (more negative "
        "is stronger)",
        json_schema_extra={"unit": "m/s^2", "harder": "down"},
    )
    wind_power: float = Field(
        ge=0.0,
        le=20.0,
        description="maximum magnitude of the linear wind pushing the lander sideways",
        json_schema_extra={"unit": "N", "harder": "up"},
    )
    turbulence_power: float = Field(
        ge=0.0,
        le=2.0,
        description="maximum magnitude of the rotational wind spinning the lander",
        json_schema_extra={"unit": "N*m", "harder": "up"},
    )


def build(params: EnvParams) -> gym.Env:
    p = LunarLanderParams.model_validate(params.model_dump())
    return gym.make(
        "LunarLander-v3",
        continuous=False,
        enable_wind=True,
        gravity=p.gravity,
        wind_power=p.wind_power,
        turbulence_power=p.turbulence_power,
    )


def reparametrize(env: gym.Env, params: EnvParams) -> None:
    """Set new parameters on a built LunarLander; they take effect at its next reset.

    Gymnasium's LunarLander reads ``gravity`` when its ``reset`` builds the Box2D world,
    and ``wind_power``/``turbulence_power`` at every step, all from attributes of the
    unwrapped env, so setting those attributes is enough.
    """
    p = LunarLanderParams.model_validate(params.model_dump())
    inner = env.unwrapped
    for name in ("gravity", "wind_power", "turbulence_power"):
        if not hasattr(inner, name):
            raise TypeError(f"{type(inner).__name__} has no attribute {name!r}: not a LunarLander")
        setattr(inner, name, getattr(p, name))


DESCRIPTION = """\
LunarLander (gymnasium LunarLander-v3, discrete actions, wind always enabled). A lander
starts at the top centre of the screen with a random push on its centre of mass and must
land on the pad between the two flags. Observations: 8 numbers (position x and y,
velocity x and y, angle, angular velocity, and one flag per leg touching the ground).
Actions: 4 (do nothing, fire left engine, fire main engine, fire right engine).
Reward: moving from the top to the pad and stopping there is worth about 100 to 140;
drifting away from the pad costs reward; a crash costs 100 more and coming to rest earns
100 more; each leg on the ground earns 10; each frame of main engine costs 0.3 and of a
side engine 0.03. An episode scoring 200 or more counts as solved.
An episode ends when the lander crashes (its body touches the ground), leaves the screen
(|x| > 1), comes to rest (its body falls asleep), or after 1000 steps."""

FAMILY = EnvFamily(
    name="lunar-lander",
    params_model=LunarLanderParams,
    build=build,
    description=DESCRIPTION,
    solved_return=200.0,
    default_params={"gravity": -10.0, "wind_power": 0.0, "turbulence_power": 0.0},
    reparametrize=reparametrize,
)
