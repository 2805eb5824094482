"""Greedy evaluation of a policy on many environments at once.

All environments step in lock-step and one batched call of the policy chooses every
action, so evaluating 10 environments x 100 episodes costs about as many policy calls as
the longest chain of episodes, not as the total number of steps.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import gymnasium as gym
import numpy as np

Policy = Callable[[np.ndarray], np.ndarray]


def run_episodes(
    policy: Policy, envs: Sequence[gym.Env], episodes: int = 1
) -> tuple[np.ndarray, np.ndarray]:
    """Play ``episodes`` greedy episodes on each env, all envs in lock-step.

    Envs are reset without a seed: seed them (`EnvFamily.make` does) for repeatable
    results. Returns ``(returns, lengths)``, each of shape ``(len(envs), episodes)``.
    """
    n = len(envs)
    returns = np.zeros((n, episodes))
    lengths = np.zeros((n, episodes), dtype=np.int64)
    if n == 0 or episodes == 0:
        return returns, lengths
    obs = np.stack([env.reset()[0] for env in envs]).astype(np.float32)
    done_count = np.zeros(n, dtype=np.int64)
    ep_return = np.zeros(n)
    ep_length = np.zeros(n, dtype=np.int64)
    active = np.ones(n, dtype=bool)
    while active.any():
        idx = np.flatnonzero(active)
        actions = policy(obs[idx])
        for j, a in zip(idx, actions, strict=True):
            o, r, term, trunc, _ = envs[j].step(int(a))
            ep_return[j] += float(r)
            ep_length[j] += 1
            if term or trunc:
                k = done_count[j]
                returns[j, k], lengths[j, k] = ep_return[j], ep_length[j]
                done_count[j] = k + 1
                ep_return[j], ep_length[j] = 0.0, 0
                if done_count[j] == episodes:
                    active[j] = False
                    continue
                o, _ = envs[j].reset()
            obs[j] = o
    return returns, lengths


def run_episodes_sequential(
    policy: Policy, envs: Sequence[gym.Env], episodes: int = 1
) -> tuple[np.ndarray, np.ndarray]:
    """The same as `run_episodes`, one episode at a time (the reference for benchmarks)."""
    returns = np.zeros((len(envs), episodes))
    lengths = np.zeros((len(envs), episodes), dtype=np.int64)
    for i, env in enumerate(envs):
        for k in range(episodes):
            obs, _ = env.reset()
            done = False
            while not done:
                a = policy(np.asarray(obs, dtype=np.float32)[None])[0]
                obs, r, term, trunc, _ = env.step(int(a))
                returns[i, k] += float(r)
                lengths[i, k] += 1
                done = term or trunc
    return returns, lengths
