"""The teacher registry: built-in teachers come in through the ``acl_llm.teachers``
entry-point group like third-party ones, so there is no list of names to keep."""

from __future__ import annotations

from typing import Any

import numpy as np

from acl_llm.envs import EnvFamily, Registry

from .base import Teacher

TEACHERS: Registry[type[Teacher]] = Registry("teacher", "acl_llm.teachers")


def get_teacher(name: str) -> type[Teacher]:
    """The teacher class registered as ``name``."""
    return TEACHERS.get(name)


def build_teacher(family: EnvFamily, name: str, options: dict[str, Any], seed: int) -> Teacher:
    """A registered teacher with validated options and its own generator."""
    cls = get_teacher(name)
    config = cls.Config.model_validate(options)
    return cls(family=family, config=config, rng=np.random.default_rng(seed))
