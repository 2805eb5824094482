"""Stable-Baselines3 DQN and PPO as `Learner`s: ``sb3-dqn`` and ``sb3-ppo``.

Behind the optional ``[sb3]`` extra: this module imports SB3 only when a learner is
built, so the registry lists these learners without it and building one says which
extra to install.

How the contract maps onto SB3:

* the model's one environment is a `_Slot` that holds the env `train` was given;
  a new env is put into the slot and SB3 resets it (a fresh episode), the same env
  goes on with the running episode (``learn(..., reset_num_timesteps=False)``), and
  an episode hook (episode teachers) may swap the env at an episode end, before SB3
  resets it. Weights, optimizer, replay memory or half-filled rollout carry over;
* each `train` takes exactly the steps asked for (`sb3_algos`); metrics rows come from
  a callback at every ``eval_every``-th step (`sb3_callback.RunnerCallback`);
* SB3 draws from the global generators of ``random``, NumPy and torch. Each learner
  keeps its own copy of their states and swaps it in around its SB3 calls, so
  learners trained side by side (``--seeds``) do not disturb one another, the
  caller's generators are left as they were, and a checkpoint holds them: resume is
  exact;
* a saved learner is tensors and plain data (`sb3_state`: weights, optimizer, counters,
  replay or rollout arrays), never SB3's pickled formats; loading rebuilds the model
  through SB3's constructor from the saved config and restores them into it.
"""

from __future__ import annotations

import copy
import math
import random
from abc import abstractmethod
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from typing import Any, ClassVar, TypeVar, cast

import gymnasium as gym
import numpy as np
import torch
from pydantic import BaseModel

from . import serial
from .base import EpisodeHook, Learner, TrainLog
from .sb3_config import SB3DQNConfig, SB3PPOConfig, require_sb3


class _Slot(gym.Env):
    """The environment SB3 sees: the current one of the run, which may change."""

    def __init__(self, observation_space: gym.Space, action_space: gym.Space) -> None:
        # copies: SB3 seeds and draws from the action space, which must be this run's own
        self.observation_space = copy.deepcopy(observation_space)
        self.action_space = copy.deepcopy(action_space)
        self.inner: gym.Env | None = None
        self.hook: EpisodeHook | None = None
        self.episodes: list[tuple[float, int]] = []
        self.ep_return, self.ep_length = 0.0, 0
        self.steps = 0

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        assert self.inner is not None
        self.ep_return, self.ep_length = 0.0, 0
        return self.inner.reset(seed=seed, options=options)  # SB3 never seeds it: None

    def step(self, action: Any):
        assert self.inner is not None
        obs, reward, term, trunc, info = self.inner.step(action)
        self.steps += 1
        self.ep_return += float(reward)
        self.ep_length += 1
        if term or trunc:
            self.episodes.append((self.ep_return, self.ep_length))
            if self.hook is not None:
                new = self.hook(self.ep_return, self.ep_length)
                if new is not None:
                    self.inner = new  # SB3 resets it next: the new env's first episode
        return obs, reward, term, trunc, info


def _seeded_states(seed: int) -> tuple[Any, Any, torch.Tensor]:
    """States of the generators of ``random``, NumPy and torch seeded with ``seed``
    (as SB3's ``set_random_seed``), without touching the global ones."""
    py = random.Random(seed).getstate()
    np_state = np.random.RandomState(seed % 2**32).get_state()
    torch_state = torch.Generator().manual_seed(seed).get_state()
    return py, np_state, torch_state


SB3ConfigT = TypeVar("SB3ConfigT", bound=SB3DQNConfig | SB3PPOConfig)


class SB3Learner(Learner[SB3ConfigT]):
    """An SB3 algorithm behind the `Learner` contract (see the module docstring)."""

    name: ClassVar[str]
    #: The algorithm's own counters, stored beside `sb3_state.COUNTERS`.
    counters: ClassVar[tuple[str, ...]] = ()
    Config: ClassVar[type[SB3DQNConfig] | type[SB3PPOConfig]]

    def __init__(
        self, observation_space: gym.Space, action_space: gym.Space, config: SB3ConfigT
    ) -> None:
        require_sb3()
        from stable_baselines3.common.logger import Logger
        from stable_baselines3.common.vec_env import DummyVecEnv

        from .sb3_callback import LossTracker

        self.config = config
        self._slot = _Slot(observation_space, action_space)
        self._vec = DummyVecEnv([lambda: self._slot])
        self._logger = Logger(folder=None, output_formats=[])
        self._losses = LossTracker()
        self._rng = _seeded_states(config.seed)
        self._saved_episode: dict[str, Any] | None = None
        with self._own_rng():  # the initial weights come from torch's generator
            self.model = self._build()
            self.model.set_logger(self._logger)
            self.model.action_space.seed(config.seed)

    # -- what each algorithm fills in ---------------------------------------------------
    @abstractmethod
    def _build(self) -> Any:
        """A new SB3 model on ``self._vec`` from ``self.config``."""

    @abstractmethod
    def _memory(self) -> dict[str, Any]:
        """What the algorithm learns from next (replay buffer, rollout), as arrays."""

    @abstractmethod
    def _set_memory(self, data: dict[str, Any]) -> None:
        """Restore what `_memory` gave (its arrays numpy or tensors)."""

    # -- the contract --------------------------------------------------------------------
    @classmethod
    def config_values(cls, defaults: BaseModel) -> dict[str, Any]:
        """The run's `DQNConfig` under SB3's names (`SB3DQNConfig.from_dqn`)."""
        return cls.Config.from_dqn(defaults)

    @classmethod
    def make_config(cls, defaults: BaseModel, options: Mapping[str, Any], seed: int) -> SB3ConfigT:
        require_sb3()  # a missing extra fails when the run is configured, not later
        return super().make_config(defaults, options, seed)

    @classmethod
    def for_env(cls, env: gym.Env, config: SB3ConfigT | None = None) -> SB3Learner[SB3ConfigT]:
        config = config or cast(SB3ConfigT, cls.Config())
        return cls(env.observation_space, env.action_space, config)

    @property
    def step(self) -> int:
        return self._slot.steps

    def describe(self) -> dict[str, Any]:
        return {"name": self.name, **self.config.model_dump()}

    def act(self, obs: np.ndarray) -> np.ndarray:
        actions, _ = self.model.predict(np.asarray(obs, dtype=np.float32), deterministic=True)
        return np.asarray(actions).reshape(len(obs))

    @contextmanager
    def _own_rng(self) -> Iterator[None]:
        outer = random.getstate(), np.random.get_state(), torch.get_rng_state()
        random.setstate(self._rng[0])
        np.random.set_state(self._rng[1])
        torch.set_rng_state(self._rng[2])
        try:
            yield
        finally:
            self._rng = random.getstate(), np.random.get_state(), torch.get_rng_state()
            random.setstate(outer[0])
            np.random.set_state(outer[1])
            torch.set_rng_state(outer[2])

    def train(
        self,
        env: gym.Env,
        steps: int,
        *,
        eval_envs: Sequence[gym.Env] = (),
        on_episode_end: EpisodeHook | None = None,
        score_episodes: bool = False,
    ) -> TrainLog:
        from .sb3_callback import RunnerCallback

        if score_episodes:
            raise ValueError(f"{type(self).__name__} does not score its episodes")

        log, slot = TrainLog(), self._slot
        if self._saved_episode is not None:  # after a full load: the saved episode goes on
            slot.inner = env
            slot.ep_return = self._saved_episode["return"]
            slot.ep_length = self._saved_episode["length"]
            self._saved_episode = None
        elif env is not slot.inner:
            slot.inner = env
            self.model._last_obs = None  # learn() resets the env: a fresh episode
        slot.hook, slot.episodes = on_episode_end, log.episodes
        callback = RunnerCallback(
            self.act, eval_envs, self.config.eval_every, self._losses, log.rows
        )
        try:
            with self._own_rng():
                self.model.learn(
                    steps, callback=callback, log_interval=None, reset_num_timesteps=False
                )
            self._losses.poll(self.model)  # the last update's loss, before any save
        finally:
            slot.hook, slot.episodes = None, []
        log.steps = steps
        return log

    def end_episode(self) -> None:
        """Drop the running (or loaded) episode: the next `train` resets its env first."""
        self._saved_episode = None
        self._slot.inner = None
        self.model._last_obs = None

    # -- persistence -------------------------------------------------------------------
    def state_dict(self, *, include_memory: bool = True) -> dict[str, Any]:
        from .sb3_state import model_state

        state: dict[str, Any] = {
            "name": self.name,
            "config": self.config.model_dump(),
            "model": model_state(self.model, self.counters),
            "rng": copy.deepcopy(self._rng),
            "action_rng": copy.deepcopy(self.model.action_space.np_random.bit_generator.state),
            "losses": self._losses.state(),
        }
        if include_memory:
            state["memory"] = self._memory()
            if self._saved_episode is not None:
                state["episode"] = dict(self._saved_episode)
            elif self._slot.inner is not None:
                state["episode"] = {"return": self._slot.ep_return, "length": self._slot.ep_length}
        return state

    def reseed(self, seed: int) -> None:
        """The generators SB3 draws from (`_own_rng`) and the action space's, from
        ``seed``, as a new learner of that seed has them."""
        self._rng = _seeded_states(seed)
        self.model.action_space.seed(seed)

    def load_state_dict(self, state: dict[str, Any]) -> None:
        if state.get("name") != self.name:
            raise ValueError(
                f"a saved {state.get('name')!r} learner cannot be loaded into {self.name!r}"
            )
        from .sb3_state import set_model_state

        config = cast(SB3ConfigT, self.Config.model_validate(state["config"]))
        py_rng, np_rng, torch_rng = state["rng"]
        rng = (py_rng, serial.to_numpy(np_rng), torch_rng)
        self.config = config
        with self._own_rng():  # rebuilding draws initial weights; the saved ones replace them
            model = self._build()
        model.set_logger(self._logger)
        set_model_state(model, state["model"], self.counters)
        model.action_space.np_random.bit_generator.state = state["action_rng"]
        self.model, self._rng = model, rng
        if "memory" in state:
            self._set_memory(state["memory"])
        self._losses.set_state(state["losses"])
        self._slot.inner, self._slot.steps = None, int(model.num_timesteps)
        self._saved_episode = state.get("episode")
        if self._saved_episode is None:
            model._last_obs = None  # no running episode saved: the next train starts one


class SB3DQN(SB3Learner[SB3DQNConfig]):
    """``sb3-dqn``: Stable-Baselines3 DQN with `SB3DQNConfig` (near the paper's DQN)."""

    name = "sb3-dqn"
    Config = SB3DQNConfig
    #: DQN's calls of ``_on_step`` (the target copy's period) and `PiecewiseDQN`'s cycle.
    counters = ("_n_calls", "cycle_steps", "_cycle_done")

    def _build(self) -> Any:
        from .sb3_algos import PiecewiseDQN

        c = self.config
        return PiecewiseDQN(
            "MlpPolicy",
            self._vec,
            learning_rate=c.learning_rate,
            buffer_size=c.buffer_size,
            learning_starts=c.learning_starts,
            batch_size=c.batch_size,
            tau=c.tau,
            gamma=c.gamma,
            train_freq=c.train_freq,
            gradient_steps=c.gradient_steps,
            target_update_interval=c.target_update_interval,
            exploration_initial_eps=c.exploration_initial_eps,
            exploration_final_eps=c.exploration_final_eps,
            exploration_decay=c.exploration_decay,
            max_grad_norm=math.inf if c.max_grad_norm is None else c.max_grad_norm,
            policy_kwargs={"net_arch": list(c.net_arch)},
            device="cpu",
            verbose=0,
        )

    @property
    def epsilon(self) -> float:
        return float(self.model.exploration_rate)

    def _memory(self) -> dict[str, Any]:
        """The replay buffer's filled rows."""
        from .sb3_state import REPLAY, buffer_state

        return buffer_state(self.model.replay_buffer, REPLAY, filled_only=True)

    def _set_memory(self, data: dict[str, Any]) -> None:
        from .sb3_state import set_buffer_state

        set_buffer_state(self.model.replay_buffer, data, filled_only=True)


class SB3PPO(SB3Learner[SB3PPOConfig]):
    """``sb3-ppo``: Stable-Baselines3 PPO with `SB3PPOConfig` (SB3 defaults, 16x16)."""

    name = "sb3-ppo"
    Config = SB3PPOConfig

    def _build(self) -> Any:
        from .sb3_algos import PiecewisePPO

        c = self.config
        return PiecewisePPO(
            "MlpPolicy",
            self._vec,
            learning_rate=c.learning_rate,
            n_steps=c.n_steps,
            batch_size=c.batch_size,
            n_epochs=c.n_epochs,
            gamma=c.gamma,
            gae_lambda=c.gae_lambda,
            clip_range=c.clip_range,
            normalize_advantage=c.normalize_advantage,
            ent_coef=c.ent_coef,
            vf_coef=c.vf_coef,
            max_grad_norm=c.max_grad_norm,
            policy_kwargs={"net_arch": list(c.net_arch)},
            device="cpu",
            verbose=0,
        )

    def _memory(self) -> dict[str, Any]:
        """The rollout being filled (PPO's memory between updates)."""
        from .sb3_state import ROLLOUT, buffer_state

        return buffer_state(self.model.rollout_buffer, ROLLOUT, filled_only=False)

    def _set_memory(self, data: dict[str, Any]) -> None:
        from .sb3_state import set_buffer_state

        set_buffer_state(self.model.rollout_buffer, data, filled_only=False)
