"""An env family of your own: a pydantic parameter model (the bounds, written once), a
factory, and a description for prompts. Teachers and `CurriculumEnv` take it as it is.

Run: `python examples/own_family.py`. The family here is CartPole-v1 with the pole's
half-length as its one parameter; a longer pole falls more slowly, so it is easier.
To make it a `runner --env` choice, register `FAMILY` as an entry point of your package:

    [project.entry-points."acl_llm.envs"]
    long-pole = "my_package.family:FAMILY"
"""

from __future__ import annotations

import gymnasium as gym
from pydantic import Field

from acl_llm.envs import EnvFamily, EnvParams
from acl_llm.teachers import CurriculumEnv


class PoleParams(EnvParams):
    """CartPole-v1 with a pole of adjustable half-length (gymnasium's default: 0.5)."""

    length: float = Field(
        ge=0.2,
        le=2.0,
        description="half the pole's length, in metres",
        json_schema_extra={"unit": "m", "harder": "down"},
    )


def build(params: EnvParams) -> gym.Env:
    p = PoleParams.model_validate(params.model_dump())
    env = gym.make("CartPole-v1")
    inner = env.unwrapped
    inner.length = p.length  # type: ignore[attr-defined]
    inner.polemass_length = inner.masspole * p.length  # type: ignore[attr-defined]
    return env


FAMILY = EnvFamily(
    name="long-pole",
    params_model=PoleParams,
    build=build,
    description="CartPole-v1: keep the pole upright by pushing the cart left or right; "
    "reward 1 per step, at most 500 steps.",
    solved_return=475.0,
    low_return=50.0,
    default_params={"length": 0.5},
)

if __name__ == "__main__":
    env = CurriculumEnv(FAMILY, teacher="dr", horizon=1_000, seed=0, total_steps=2_000)
    obs, info = env.reset(seed=0)
    for _ in range(2_000):
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        if terminated or truncated:
            obs, info = env.reset()
    lengths = sorted(round(entry["params"]["length"], 2) for entry in env.curriculum)
    print(f"{len(env.curriculum)} environments, pole half-lengths {lengths[0]} to {lengths[-1]}")
    env.close()
