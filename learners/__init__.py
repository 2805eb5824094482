"""Learners: the `Learner` contract, Double DQN, replay memory, greedy evaluation.

Knows gymnasium and torch; not teachers, the runner, or the project's env families.
"""

from .base import METRIC_KEYS, EpisodeHook, Learner, TrainLog
from .dqn import DoubleDQN, DQNConfig
from .evaluate import run_episodes, run_episodes_sequential
from .replay import ReplayMemory

__all__ = [
    "METRIC_KEYS",
    "DQNConfig",
    "DoubleDQN",
    "EpisodeHook",
    "Learner",
    "ReplayMemory",
    "TrainLog",
    "run_episodes",
    "run_episodes_sequential",
]
