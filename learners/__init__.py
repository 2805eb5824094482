"""Learners: the `Learner` contract, Double DQN, replay memory, greedy evaluation.

Knows gymnasium and torch and, behind the ``[sb3]`` extra, Stable-Baselines3
(``learners/sb3*.py``, imported only when used); not teachers, the runner, or the
project's env families (only the vector protocol of ``envs/vector.py``, to step a
vectorized family's copies in one call).

The names below load on first use (`__getattr__`), so that importing a torch-free
module of the package (`dqn_config`, `sb3_config`) does not import torch.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from .base import METRIC_KEYS, EpisodeHook, Learner, TrainJob, TrainLog
    from .dqn import DoubleDQN
    from .dqn_config import DQNConfig
    from .evaluate import run_episodes, run_episodes_parallel, run_episodes_sequential
    from .fast_dqn import FastDQN
    from .replay import ReplayMemory

#: Exported name -> the module of the package that defines it.
_WHERE = {
    "METRIC_KEYS": "base",
    "EpisodeHook": "base",
    "Learner": "base",
    "TrainJob": "base",
    "TrainLog": "base",
    "DoubleDQN": "dqn",
    "DQNConfig": "dqn_config",
    "FastDQN": "fast_dqn",
    "ReplayMemory": "replay",
    "run_episodes": "evaluate",
    "run_episodes_parallel": "evaluate",
    "run_episodes_sequential": "evaluate",
}

__all__ = [
    "METRIC_KEYS",
    "DQNConfig",
    "DoubleDQN",
    "EpisodeHook",
    "FastDQN",
    "Learner",
    "ReplayMemory",
    "TrainJob",
    "TrainLog",
    "run_episodes",
    "run_episodes_parallel",
    "run_episodes_sequential",
]


def __getattr__(name: str) -> Any:
    if name not in _WHERE:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{_WHERE[name]}", __name__), name)
    globals()[name] = value  # later lookups skip this function
    return value
