"""Learners: the `Learner` contract, Double DQN, replay memory, greedy evaluation.

Knows gymnasium and torch and, behind the ``[sb3]`` extra, Stable-Baselines3
(``learners/sb3*.py``, imported only when used); not teachers, the runner, or the
project's env families.
"""

from .base import METRIC_KEYS, EpisodeHook, Learner, TrainJob, TrainLog
from .dqn import DoubleDQN, DQNConfig
from .evaluate import run_episodes, run_episodes_parallel, run_episodes_sequential
from .fast_dqn import FastDQN
from .replay import ReplayMemory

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
