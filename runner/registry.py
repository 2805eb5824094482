"""The learner registry (learners know nothing of the runner, so it lives here)."""

from __future__ import annotations

import gymnasium as gym

from acl_llm.envs import Registry
from acl_llm.learners import Learner

from .config import RunConfig

LEARNERS: Registry[type[Learner]] = Registry("learner", "acl_llm.learners")


def make_learner(config: RunConfig, env: gym.Env) -> Learner:
    """The configured learner, sized for ``env`` and seeded from the run's seed."""
    cls = LEARNERS.get(config.learner)
    seed = config.seeds()["learner"]
    learner_config = config.dqn.model_copy(update={"seed": seed})
    return cls.for_env(env, learner_config)  # type: ignore[attr-defined]
