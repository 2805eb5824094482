"""Env families: a parameter model, its space, a factory and the text prompts show.

A family is everything the rest of the project needs to know about one parametrised
gymnasium environment. Adding an environment means writing one module that builds an
`EnvFamily` and registering it (in code, or as an ``acl_llm.envs`` entry point).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np
from pydantic import BaseModel, ConfigDict

from .challenge import Challenge, Region
from .registry import Registry
from .space import Box, ParamSpace


class EnvParams(BaseModel):
    """Base of every family's parameter model: frozen, strict, no extra keys, finite."""

    model_config = ConfigDict(frozen=True, extra="forbid", strict=True, allow_inf_nan=False)

    def as_dict(self) -> dict[str, float]:
        return self.model_dump()


@dataclass(frozen=True)
class EnvFamily:
    """A parametrised environment.

    Attributes:
        name: registry name, e.g. ``"lunar-lander"``.
        params_model: the pydantic model of one parameter set (bounds live there only).
        build: ``params -> gymnasium.Env``, unseeded.
        description: what the environment is, its reward and when episodes end
            (read by prompts).
        solved_return: the return at which the task counts as solved.
        low_return: a return below which a flat learning curve counts as "not
            learning" (the rules teacher's default threshold for going easier).
        default_params: a typical parameter set (sizes the learner, CLI defaults); the
            family's default environment (`default`), which runs can be evaluated on.
        reparametrize: optional fast path, ``(env, params) -> None``: give an env built
            by ``build`` new parameters in place, so that its next ``reset()`` plays them.
            Teachers that switch every episode use it through `switch` instead of
            building a new env each time. Leave it None when a family cannot.
        challenge: set on a challenge variant (`envs.challenge`): its kind, scripted
            policies, documented measurements and the target region the test set is
            drawn from.
    """

    name: str
    params_model: type[EnvParams]
    build: Callable[[EnvParams], gym.Env]
    description: str
    solved_return: float
    low_return: float = 0.0
    default_params: dict[str, float] = field(default_factory=dict)
    reparametrize: Callable[[gym.Env, EnvParams], None] | None = None
    challenge: Challenge | None = None

    @property
    def space(self) -> ParamSpace:
        return ParamSpace(self.params_model)

    def params(self, values: dict[str, Any] | BaseModel) -> EnvParams:
        """Validated parameters of this family."""
        if isinstance(values, self.params_model):
            return values
        if isinstance(values, BaseModel):
            values = values.model_dump()
        return self.params_model.model_validate(values)

    def default(self) -> EnvParams:
        """The family's default environment: `default_params`, validated."""
        return self.params(self.default_params)

    def make(self, params: EnvParams, seed: int) -> gym.Env:
        """A new environment with ``params``, reset once with ``seed`` (env and action space)."""
        env = self.build(self.params(params))
        env.reset(seed=seed)
        env.action_space.seed(seed)
        return env

    def switch(self, env: gym.Env | None, params: EnvParams, seed: int) -> gym.Env:
        """An env playing ``params`` from its next reset: ``env`` itself through
        `reparametrize` when the family has it, else a new one from `make` (``env`` is
        then closed). ``seed`` seeds a new env only; a reused one keeps its generator."""
        params = self.params(params)
        if env is not None and self.reparametrize is not None:
            self.reparametrize(env, params)
            return env
        if env is not None:
            env.close()
        return self.make(params, seed)

    def test_set(self, n: int = 10, seed: int = 2024) -> list[EnvParams]:
        """``n`` parameter sets drawn uniformly within the bounds (a challenge's: within its
        target region); same seed, same set."""
        rng = np.random.default_rng(seed)
        target = self.challenge.target if self.challenge is not None else None
        if target is None:
            return self.space.sample(rng, n)  # type: ignore[return-value]
        box = self.region_box(target)
        units = rng.uniform(0.0, 1.0, size=(n, len(self.space.specs)))
        return [self.params(self.space.from_unit(u, box)) for u in units]

    def region_box(self, region: Region) -> Box:
        """The box of ``region`` (a parameter left out spans its whole range)."""
        low, high = self.space.bounds()
        spans = [
            region.get(name, (lo, hi))
            for name, lo, hi in zip(self.space.names, low, high, strict=True)
        ]
        return np.array([s[0] for s in spans]), np.array([s[1] for s in spans])


FAMILIES: Registry[EnvFamily] = Registry("env family", "acl_llm.envs")


def get_family(name: str) -> EnvFamily:
    """The registered env family called ``name``."""
    return FAMILIES.get(name)
