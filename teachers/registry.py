"""The teacher registry: built-in teachers come in through the ``acl_llm.teachers``
entry-point group like third-party ones, so there is no list of names to keep."""

from __future__ import annotations

from acl_llm.envs import Registry

from .base import Teacher

TEACHERS: Registry[type[Teacher]] = Registry("teacher", "acl_llm.teachers")


def get_teacher(name: str) -> type[Teacher]:
    """The teacher class registered as ``name``."""
    return TEACHERS.get(name)
