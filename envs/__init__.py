"""Env families, parameter models and spaces, test-set sampling.

Imports no other package of the project.
"""

from .family import FAMILIES, EnvFamily, EnvParams, get_family
from .registry import Registry, UnknownNameError
from .settings import Settings
from .space import ParamSpace, ParamSpec

__all__ = [
    "FAMILIES",
    "EnvFamily",
    "EnvParams",
    "ParamSpace",
    "ParamSpec",
    "Registry",
    "Settings",
    "UnknownNameError",
    "get_family",
]
