"""SB3's DQN and PPO made to train in pieces of exactly the steps asked for.

The runner calls ``learn(n, reset_num_timesteps=False)`` once per piece, with pieces
that need not line up with SB3's own cycles. Left alone, PPO would finish its rollout
(``n_steps``) and DQN its ``train_freq`` cycle past the end of a piece. Here a piece
stops at its last step and the next one goes on with the half-filled rollout or cycle,
so a run split into pieces takes the same steps as one in a single ``learn`` call.

`PiecewiseDQN` also replaces SB3's linear exploration schedule (relative to one
``learn`` call) by the paper's multiplicative decay per step, counted over the run.
Imports SB3: load this module only once `require_sb3` has passed.
"""

from __future__ import annotations

from typing import Any

from stable_baselines3 import DQN, PPO
from stable_baselines3.common.buffers import ReplayBuffer, RolloutBuffer
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.noise import ActionNoise
from stable_baselines3.common.type_aliases import RolloutReturn, TrainFreq, TrainFrequencyUnit
from stable_baselines3.common.vec_env import VecEnv


def _steps_left(model: DQN | PPO) -> int:
    """Steps the running ``learn`` call may still take."""
    return model._total_timesteps - model.num_timesteps


class PiecewiseDQN(DQN):
    """DQN whose ``train_freq`` cycle may span several ``learn`` calls."""

    def __init__(self, *args: Any, exploration_decay: float = 1.0, **kwargs: Any) -> None:
        self.exploration_decay = exploration_decay
        #: Steps of the running ``train_freq`` cycle already taken.
        self.cycle_steps = 0
        self._cycle_done = False
        super().__init__(*args, **kwargs)

    def collect_rollouts(
        self,
        env: VecEnv,
        callback: BaseCallback,
        train_freq: TrainFreq,
        replay_buffer: ReplayBuffer,
        action_noise: ActionNoise | None = None,
        learning_starts: int = 0,
        log_interval: int | None = None,
    ) -> RolloutReturn:
        n = min(train_freq.frequency - self.cycle_steps, _steps_left(self))
        rollout = super().collect_rollouts(
            env,
            callback,
            TrainFreq(n, TrainFrequencyUnit.STEP),
            replay_buffer,
            action_noise,
            learning_starts,
            log_interval,
        )
        self.cycle_steps = (self.cycle_steps + rollout.episode_timesteps) % train_freq.frequency
        self._cycle_done = self.cycle_steps == 0
        return rollout

    def train(self, gradient_steps: int, batch_size: int = 100) -> None:
        if self._cycle_done:
            super().train(gradient_steps, batch_size)

    @property
    def exploration_rate(self) -> float:
        """The paper's epsilon after ``num_timesteps`` steps: start * decay^steps, floored."""
        return max(
            self.exploration_final_eps,
            self.exploration_initial_eps * self.exploration_decay**self.num_timesteps,
        )

    @exploration_rate.setter
    def exploration_rate(self, value: float) -> None:
        """SB3 sets its linear schedule's value here; the decay above replaces it."""


class PiecewisePPO(PPO):
    """PPO whose rollout may span several ``learn`` calls; it trains once it is full."""

    def collect_rollouts(
        self,
        env: VecEnv,
        callback: BaseCallback,
        rollout_buffer: RolloutBuffer,
        n_rollout_steps: int,
    ) -> bool:
        start = 0 if rollout_buffer.full else rollout_buffer.pos
        n = min(n_rollout_steps - start, _steps_left(self))
        if start:  # go on filling the rollout: SB3 empties the buffer first
            rollout_buffer.reset = lambda: None  # type: ignore[method-assign]
        try:
            return super().collect_rollouts(env, callback, rollout_buffer, n)
        finally:
            if start:
                del rollout_buffer.reset
        # The returns and advantages SB3 computes for a half-filled rollout are
        # recomputed over the whole buffer by the call that fills it.

    def train(self) -> None:
        if self.rollout_buffer.full:
            super().train()
