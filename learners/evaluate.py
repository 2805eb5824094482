"""Greedy evaluation of a policy on many environments at once.

All environments step in lock-step and one batched call of the policy chooses every
action, so evaluating 10 environments x 100 episodes costs about as many policy calls as
the longest chain of episodes, not as the total number of steps.
"""

from __future__ import annotations

import multiprocessing
import os
from collections.abc import Callable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np

from acl_llm.envs.vector import gather, slot_of
from acl_llm.learners.processes import die_with_parent

Policy = Callable[[np.ndarray], np.ndarray]


def run_episodes(
    policy: Policy, envs: Sequence[gym.Env], episodes: int = 1
) -> tuple[np.ndarray, np.ndarray]:
    """Play ``episodes`` greedy episodes on each env, all envs in lock-step.

    Envs are reset without a seed: seed them (`EnvFamily.make` does) for repeatable
    results. Envs of a vectorized family (envs/vector.py) are gathered into one vector
    and stepped in one call. Returns ``(returns, lengths)``, each of shape
    ``(len(envs), episodes)``.
    """
    n = len(envs)
    returns = np.zeros((n, episodes))
    lengths = np.zeros((n, episodes), dtype=np.int64)
    if n == 0 or episodes == 0:
        return returns, lengths
    step = _stepper(envs)
    obs = np.stack([env.reset()[0] for env in envs]).astype(np.float32)
    done_count = np.zeros(n, dtype=np.int64)
    ep_return = np.zeros(n)
    ep_length = np.zeros(n, dtype=np.int64)
    active = np.ones(n, dtype=bool)
    while active.any():
        idx = np.flatnonzero(active)
        o, r, term, trunc = step(idx, np.asarray(policy(obs[idx])))
        obs[idx] = o
        ep_return[idx] += r
        ep_length[idx] += 1
        for j in idx[term | trunc].tolist():
            k = done_count[j]
            returns[j, k], lengths[j, k] = ep_return[j], ep_length[j]
            done_count[j] = k + 1
            ep_return[j], ep_length[j] = 0.0, 0
            if done_count[j] == episodes:
                active[j] = False
            else:
                obs[j] = envs[j].reset()[0]
    return returns, lengths


#: Steps envs ``idx`` with ``actions``: next observations, rewards, terminated, truncated.
_Step = Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, ...]]


def _stepper(envs: Sequence[gym.Env]) -> _Step:
    """One vector call when every env is a slot of one vectorized family, else a loop."""
    slots = [slot_of(env) for env in envs]
    kinds = {type(s.vector) for s in slots if s is not None}
    if all(s is not None for s in slots) and len(kinds) == 1:
        vector = gather([s for s in slots if s is not None])
        return vector.step

    def step(idx: np.ndarray, actions: np.ndarray) -> tuple[np.ndarray, ...]:
        results = [envs[j].step(int(a)) for j, a in zip(idx.tolist(), actions, strict=True)]
        return (
            np.array([r[0] for r in results], dtype=np.float32),
            np.array([float(r[1]) for r in results]),
            np.array([r[2] for r in results], dtype=bool),
            np.array([r[3] for r in results], dtype=bool),
        )

    return step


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


def run_episodes_parallel(
    policy: Policy, envs: Sequence[gym.Env], episodes: int = 1, workers: int = 1
) -> tuple[np.ndarray, np.ndarray]:
    """`run_episodes` with the envs split over ``workers`` forked processes.

    Each process plays its share in lock-step; results are those of `run_episodes`
    (each env's episodes depend on that env alone). The children step copies of the
    envs: this process's env objects are left as they were, so use it on envs that
    are thrown away afterwards (a test set), not on envs reused for later episodes.
    Without ``fork`` (or with one worker) it is `run_episodes` itself.
    """
    workers = min(workers, len(envs))
    if workers <= 1 or "fork" not in multiprocessing.get_all_start_methods():
        return run_episodes(policy, envs, episodes)
    ctx = multiprocessing.get_context("fork")
    parts = [[envs[i] for i in part] for part in np.array_split(np.arange(len(envs)), workers)]
    children = []
    for part in parts[1:]:
        receive, send = ctx.Pipe(duplex=False)
        child = ctx.Process(
            target=_play_share, args=(policy, part, episodes, send, os.getpid()), daemon=True
        )
        child.start()
        send.close()
        children.append((child, receive))
    results = [run_episodes(policy, parts[0], episodes)]
    for child, receive in children:
        try:
            outcome = receive.recv()
        except EOFError:
            outcome = ("error", "the process died without an answer")
        child.join()
        if outcome[0] == "error":
            raise RuntimeError(f"evaluation worker failed: {outcome[1]}")
        results.append(outcome[1])
    return (np.concatenate([r[0] for r in results]), np.concatenate([r[1] for r in results]))


def _play_share(policy: Policy, envs: list[gym.Env], episodes: int, send: Any, parent: int) -> None:
    """A forked child: play its envs and send back the results (or the error); it ends
    with ``parent``, the process that forked it (`die_with_parent`)."""
    die_with_parent(parent)
    try:
        send.send(("ok", run_episodes(policy, envs, episodes)))
    except Exception as exc:  # reported to the parent, which raises it
        send.send(("error", f"{type(exc).__name__}: {exc}"))
    finally:
        send.close()
