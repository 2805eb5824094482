"""Metrics rows from a Stable-Baselines3 model, and a callback that reports them.

`CurriculumCallback` is for a user's own ``model.learn(..., callback=...)``: every
``eval_every`` steps it builds a row with the keys of ``metrics.jsonl`` (``METRIC_KEYS``)
and hands it to every training environment that offers ``report`` (a ``CurriculumEnv``,
found through gymnasium's ``get_wrapper_attr``, as SB3's ``VecEnv.env_method`` does):

    env = CurriculumEnv(family="lunar-lander", teacher="rules")
    model = PPO("MlpPolicy", env)
    model.learn(200_000, callback=CurriculumCallback(eval_every=5_000, eval_env=eval_env))

The row's evaluation comes from SB3's ``evaluate_policy`` on ``eval_env`` (greedy); without
one, from the training episodes finished since the previous row (Monitor's records where
SB3 wrapped the env in one, else the rewards summed here). ``loss`` is the mean of SB3's
``train/loss`` over the updates since the previous row and ``epsilon`` DQN's exploration
rate; the Q-value keys have no SB3 counterpart and are NaN (null in JSON), as is anything
with no value yet.

Imports SB3 (it raises `MissingExtraError` naming the ``[sb3]`` extra when it is missing).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from .base import NAN, metrics_row
from .evaluate import run_episodes
from .sb3_config import EXTRA_HINT, MissingExtraError

try:
    from stable_baselines3.common.base_class import BaseAlgorithm
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.evaluation import evaluate_policy
except ImportError as exc:  # pragma: no cover - exercised with SB3 hidden
    raise MissingExtraError(EXTRA_HINT) from exc


class LossTracker:
    """The mean of ``train/loss`` over the updates since the last `take`.

    SB3 records the loss of each ``train()`` call in its logger (``name_to_value``) and
    counts updates in ``_n_updates``; `poll` (called between steps) picks up each new one
    before a log dump could clear it.
    """

    def __init__(self) -> None:
        self.seen = -1
        self.total, self.count = 0.0, 0

    def poll(self, model: BaseAlgorithm) -> None:
        n = int(getattr(model, "_n_updates", 0))
        if self.seen < 0:
            self.seen = n
        if n != self.seen:
            self.seen = n
            loss = model.logger.name_to_value.get("train/loss")
            if loss is not None:
                self.total += float(loss)
                self.count += 1

    def take(self) -> float:
        mean = self.total / self.count if self.count else NAN
        self.total, self.count = 0.0, 0
        return mean

    def state(self) -> tuple[int, float, int]:
        return self.seen, self.total, self.count

    def set_state(self, state: Sequence[Any]) -> None:
        self.seen, self.total, self.count = int(state[0]), float(state[1]), int(state[2])


def sb3_row(model: BaseAlgorithm, returns: Any, lengths: Any, loss: float) -> dict[str, float]:
    """A row with every key of `METRIC_KEYS`; what SB3 cannot give (Q values) is NaN."""
    epsilon = getattr(model, "exploration_rate", NAN)
    return metrics_row(model.num_timesteps, returns, lengths, (loss, NAN, NAN, NAN), epsilon)


class CurriculumCallback(BaseCallback):
    """Every ``eval_every`` steps, ``report(row)`` to the training environments.

    Args:
        eval_every: steps between rows (SB3's ``num_timesteps``, which counts the steps
            of all copies of a VecEnv).
        eval_env: greedy evaluation on this env (gymnasium or VecEnv) with SB3's
            ``evaluate_policy``; None: the training episodes since the previous row.
        eval_episodes: episodes per evaluation.
        indices: the training env copies to report to (None: all of them, each gets
            the same row).
    """

    def __init__(
        self,
        eval_every: int = 5_000,
        eval_env: Any = None,
        eval_episodes: int = 5,
        indices: Sequence[int] | None = None,
        verbose: int = 0,
    ) -> None:
        super().__init__(verbose)
        if eval_every < 1 or eval_episodes < 1:
            raise ValueError("eval_every and eval_episodes must be at least 1")
        self.eval_every, self.eval_env, self.eval_episodes = eval_every, eval_env, eval_episodes
        self.indices = None if indices is None else list(indices)
        self.rows: list[dict[str, float]] = []
        self._losses = LossTracker()
        self._episodes: list[tuple[float, float]] = []
        self._running: list[list[float]] = []
        self._next_row = eval_every

    def _on_rollout_start(self) -> None:
        self._losses.poll(self.model)

    def _on_step(self) -> bool:
        self._losses.poll(self.model)
        self._count_episodes()
        if self.model.num_timesteps >= self._next_row:  # copies step together: n_envs a step
            self._next_row += self.eval_every * (
                1 + (self.model.num_timesteps - self._next_row) // self.eval_every
            )
            self.report(self.row())
        return True

    def _count_episodes(self) -> None:
        """Training episodes that ended this step: Monitor's record, else the sums here."""
        rewards, dones = self.locals.get("rewards"), self.locals.get("dones")
        if rewards is None or dones is None:
            return
        infos = self.locals.get("infos") or [{}] * len(dones)
        if len(self._running) != len(dones):
            self._running = [[0.0, 0] for _ in dones]
        for i, done in enumerate(dones):
            self._running[i][0] += float(rewards[i])
            self._running[i][1] += 1
            if done:
                episode = infos[i].get("episode")
                ret, length = (episode["r"], episode["l"]) if episode else self._running[i]
                self._episodes.append((float(ret), float(length)))
                self._running[i] = [0.0, 0]

    def row(self) -> dict[str, float]:
        """The row for now: evaluation (or training episodes) and the losses since the last."""
        returns: Any
        lengths: Any
        if self.eval_env is not None:
            returns, lengths = evaluate_policy(
                self.model,
                self.eval_env,
                self.eval_episodes,
                deterministic=True,
                return_episode_rewards=True,
            )
        else:
            returns = [r for r, _ in self._episodes]
            lengths = [n for _, n in self._episodes]
        self._episodes = []
        return sb3_row(self.model, returns, lengths, self._losses.take())

    def report(self, row: dict[str, float]) -> None:
        """Hand ``row`` to ``report`` of each training env (an env without one: an error)."""
        self.rows.append(row)
        self.training_env.env_method("report", row, indices=self.indices)


class RunnerCallback(BaseCallback):
    """The `Learner` adapters' own callback: a row every ``eval_every`` steps from one
    greedy episode on each of ``eval_envs`` (as the project's DQN learners do)."""

    def __init__(
        self,
        policy: Callable[[np.ndarray], np.ndarray],
        eval_envs: Sequence[Any],
        eval_every: int,
        losses: LossTracker,
        rows: list[dict[str, float]],
    ) -> None:
        super().__init__(0)
        self.policy, self.eval_envs, self.eval_every = policy, eval_envs, eval_every
        self.losses, self.rows = losses, rows

    def _on_rollout_start(self) -> None:
        self.losses.poll(self.model)

    def _on_step(self) -> bool:
        self.losses.poll(self.model)
        if self.eval_envs and self.model.num_timesteps % self.eval_every == 0:
            returns, lengths = run_episodes(self.policy, self.eval_envs, episodes=1)
            self.rows.append(sb3_row(self.model, returns, lengths, self.losses.take()))
        return True
