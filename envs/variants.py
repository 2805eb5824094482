"""The challenge variants of one base family, made alike (`Variants`).

A variant (`envs.challenge`) maps parameters of its own onto the base family's physics;
the base's description (the variant's text follows it), returns and env carry over.
`envs.cart_pole_challenges` and `envs.mountain_car_challenges` make theirs here.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Generic, TypeVar

import gymnasium as gym
from pydantic import BaseModel

from .challenge import Challenge, Goal, Kind, Policy, Region
from .family import EnvFamily, EnvParams

#: What a base family's env plays (CartPole's `CartPolePhysics`, MountainCar's force and
#: gravity).
P = TypeVar("P")


@dataclass(frozen=True)
class Variants(Generic[P]):
    """How the challenge variants of one base family are made (`variant`).

    Attributes:
        base: the family varied; its description (the variant's text follows it), its
            returns and its name (`Challenge.base`) carry over.
        make: physics -> a new env playing them (the variant's ``build``).
        apply: (env, physics) -> None: a built env plays them from its next reset (the
            variant's ``reparametrize``).
        experts: a variant's params -> physics map -> its `Challenge.experts`.
        trivial: the same -> its `Challenge.trivial`.
        goal: what an episode of the base family must do to succeed (`Challenge.goal`).
    """

    base: EnvFamily
    make: Callable[[P], gym.Env]
    apply: Callable[[gym.Env, P], None]
    experts: Callable[[Callable[[BaseModel], P]], Callable[[BaseModel], Sequence[Policy]]]
    trivial: Callable[[Callable[[BaseModel], P]], Callable[[BaseModel], Policy]]
    goal: Goal = "reach"

    def variant(
        self,
        name: str,
        params_model: type[EnvParams],
        physics: Callable[[BaseModel], P],
        kind: Kind,
        summary: str,
        text: str,
        default_params: dict[str, float],
        documented: Mapping[str, tuple[float, float]],
        target: Region | None = None,
    ) -> EnvFamily:
        """The family ``name``: parameters of ``params_model`` played through ``physics``
        (parameters of any model with its fields: they are validated as its own first)."""

        def played(params: BaseModel) -> P:
            return physics(params_model.model_validate(params.model_dump()))

        def build(params: EnvParams) -> gym.Env:
            return self.make(played(params))

        def reparametrize(env: gym.Env, params: EnvParams) -> None:
            self.apply(env, played(params))

        challenge = Challenge(
            kind=kind,
            base=self.base.name,
            summary=summary,
            experts=self.experts(physics),
            trivial=self.trivial(physics),
            target=target,
            documented=documented,
            goal=self.goal,
        )
        return dataclasses.replace(
            self.base,
            name=name,
            params_model=params_model,
            build=build,
            description=f"{self.base.description}\n{text}",
            default_params=default_params,
            reparametrize=reparametrize,
            challenge=challenge,
        )
