"""The learner contract: train on an environment for some steps, act greedily, save, load."""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar, Generic, Protocol, Self, TypeVar, cast

import gymnasium as gym
import numpy as np
from pydantic import BaseModel

from . import serial
from .evaluate import Policy, run_episodes


class EpisodeHook(Protocol):
    """Called at the end of every training episode with its return and length, and with
    its score when the training asked for one (``score_episodes``; see `Learner.train`).
    Returning an environment switches training to it from the next episode on."""

    def __call__(
        self, episode_return: float, length: int, score: float | None = None, /
    ) -> gym.Env | None: ...


def episode_scorer(env: gym.Env) -> Callable[[float], None] | None:
    """The ``report_score`` of a curriculum env (found through gymnasium's wrappers) whose
    teacher needs a learner-side score (``needs_score``), else None.

    A learner trained directly on a ``CurriculumEnv`` hands it each episode's score this
    way, after the step that ended the episode; it never imports the curriculum.
    """
    try:
        if env.get_wrapper_attr("needs_score"):
            return cast(Callable[[float], None], env.get_wrapper_attr("report_score"))
    except AttributeError:
        pass
    return None


@dataclass
class TrainLog:
    """What one call of `Learner.train` produced.

    Attributes:
        rows: one dict per evaluation point, keys as in `METRIC_KEYS`.
        episodes: (return, length) of every training episode finished during the call.
        steps: environment steps taken.
    """

    rows: list[dict[str, float]] = field(default_factory=list)
    episodes: list[tuple[float, int]] = field(default_factory=list)
    steps: int = 0

    def extend(self, later: TrainLog) -> None:
        """Append the log of a later call (its rows, episodes and steps) to this one."""
        self.rows.extend(later.rows)
        self.episodes.extend(later.episodes)
        self.steps += later.steps


#: Keys of a metrics row: the learner's global step, the greedy evaluation (return and
#: episode length over the evaluation episodes), and the training statistics since the
#: previous row (critic loss, Q values of the sampled batches, exploration rate).
METRIC_KEYS = (
    "step",
    "eval_return_mean",
    "eval_return_max",
    "eval_return_min",
    "eval_length_mean",
    "loss",
    "q_mean",
    "q_max",
    "q_min",
    "epsilon",
)


NAN = float("nan")

#: Training statistics since the previous metrics row: the mean critic loss and the
#: mean, max and min Q value of the sampled batches (NaN where there were none).
TrainStats = tuple[float, float, float, float]


def metrics_row(
    step: float, returns: Any, lengths: Any, stats: TrainStats, epsilon: float
) -> dict[str, float]:
    """A row of `METRIC_KEYS`: the learner's ``step``, the evaluation episodes' ``returns``
    and ``lengths`` (arrays of any shape; NaN when empty), the training ``stats`` and the
    exploration rate ``epsilon``."""
    r, n = np.asarray(returns, dtype=float), np.asarray(lengths, dtype=float)
    some = r.size > 0
    loss, q_mean, q_max, q_min = stats
    return {
        "step": float(step),
        "eval_return_mean": float(r.mean()) if some else NAN,
        "eval_return_max": float(r.max()) if some else NAN,
        "eval_return_min": float(r.min()) if some else NAN,
        "eval_length_mean": float(n.mean()) if some else NAN,
        "loss": float(loss),
        "q_mean": float(q_mean),
        "q_max": float(q_max),
        "q_min": float(q_min),
        "epsilon": float(epsilon),
    }


def evaluation_row(
    policy: Policy, eval_envs: Sequence[gym.Env], step: float, stats: TrainStats, epsilon: float
) -> dict[str, float]:
    """The metrics row of an evaluation point: ``policy`` plays one greedy episode on each
    of ``eval_envs`` (`run_episodes`); the other values as in `metrics_row`."""
    returns, lengths = run_episodes(policy, eval_envs, episodes=1)
    return metrics_row(step, returns, lengths, stats, epsilon)


def box_discrete_sizes(env: gym.Env, learner: str) -> tuple[int, int]:
    """``env``'s observation size and number of actions; TypeError (naming ``learner``)
    unless its observation space is a Box and its action space Discrete."""
    obs_space, act_space = env.observation_space, env.action_space
    if not isinstance(obs_space, gym.spaces.Box) or not isinstance(act_space, gym.spaces.Discrete):
        raise TypeError(f"{learner} needs a Box observation and a Discrete action space")
    return int(np.prod(obs_space.shape)), int(act_space.n)


#: Config keys a run sets itself (the flag that sets each): never a ``--learner-option``.
RUN_KEYS = {"seed": "--seed", "eval_every": "--eval-every"}


def refuse_run_keys(options: Mapping[str, Any]) -> None:
    """Raise ValueError when ``options`` name a key the run sets itself."""
    for key, flag in RUN_KEYS.items():
        if key in options:
            raise ValueError(f"--learner-option {key}: set by the run, use {flag}")


@dataclass
class TrainJob:
    """One `Learner.train` call: `run` makes it alone, `Learner.train_together` with others.

    The runner's one training request, from its loop down to a batched learner.
    """

    learner: Learner
    env: gym.Env
    steps: int
    eval_envs: Sequence[gym.Env] = ()
    on_episode_end: EpisodeHook | None = None
    #: Pass each episode's score to ``on_episode_end`` (see `Learner.train`).
    score_episodes: bool = False

    def run(self) -> TrainLog:
        """``learner.train(env, steps, ...)``: this job alone."""
        extra = {"score_episodes": True} if self.score_episodes else {}
        return self.learner.train(
            self.env,
            self.steps,
            eval_envs=self.eval_envs,
            on_episode_end=self.on_episode_end,
            **extra,
        )


#: A learner's config class: a frozen pydantic model with a ``seed`` field.
ConfigT = TypeVar("ConfigT", bound=BaseModel)


class Learner(ABC, Generic[ConfigT]):
    """An RL agent whose state (weights, memory, exploration) persists across `train` calls.

    Environments are gymnasium envs with a Box observation space and a Discrete action
    space; the learner never builds or seeds them: it is handed them, already seeded.
    Each learner class names its config class, `Config` (``Learner[ConfigT]`` types
    ``config``); its ``--learner-option`` pairs are that class's fields.
    """

    #: The config class `make_config` builds and `for_env` takes.
    Config: ClassVar[type[BaseModel]]
    #: The learner scores its episodes (`train`'s ``score_episodes``): a teacher that
    #: needs a learner-side score (PLR) can be used with it.
    scores_episodes: ClassVar[bool] = False
    config: ConfigT

    @classmethod
    @abstractmethod
    def for_env(cls, env: gym.Env, config: ConfigT | None = None) -> Self:
        """A learner sized for ``env``'s observation and action spaces (``config``: None
        for the defaults of `Config`)."""

    @classmethod
    def config_values(cls, defaults: BaseModel) -> dict[str, Any]:
        """The values `Config` takes from the run's learner settings ``defaults`` (the
        runner's `DQNConfig`: the paper's settings with the preset's overrides).

        The default suits a learner configured by that very class: all of them. A
        learner configured otherwise overrides this to map the ones it has a use for.
        """
        if not isinstance(defaults, cls.Config):
            raise TypeError(
                f"{cls.__name__} is configured by {cls.Config.__name__}, not by "
                f"{type(defaults).__name__}: override config_values to map it"
            )
        return defaults.model_dump()

    @classmethod
    def make_config(cls, defaults: BaseModel, options: Mapping[str, Any], seed: int) -> ConfigT:
        """The `Config` that `for_env` takes, from the run's: ``defaults`` (through
        `config_values`), ``options`` (its ``--learner-option`` pairs, fields of `Config`,
        on top) and the learner's ``seed``.

        A bad option raises (pydantic's ValidationError, or ValueError for a key the run
        sets itself).
        """
        refuse_run_keys(options)
        values = {**cls.config_values(defaults), **options, "seed": seed}
        return cast(ConfigT, cls.Config.model_validate(values))

    @classmethod
    def for_envs(cls, env: gym.Env, configs: Sequence[ConfigT | None]) -> list[Self]:
        """One learner per config, built so that `train_together` can step them together.

        The default builds independent learners; a learner class that batches its
        networks overrides this and `train_together`.
        """
        return [cls.for_env(env, c) for c in configs]

    @staticmethod
    def train_together(jobs: Sequence[TrainJob]) -> list[TrainLog]:
        """Run every job (each as its learner's `train` would), returning their logs.

        Each learner must end exactly as if its job had run alone. The default runs the
        jobs one after another; learners from one `for_envs` call may instead advance
        in lock-step with batched networks.
        """
        return [j.run() for j in jobs]

    @abstractmethod
    def train(
        self,
        env: gym.Env,
        steps: int,
        *,
        eval_envs: Sequence[gym.Env] = (),
        on_episode_end: EpisodeHook | None = None,
        score_episodes: bool = False,
    ) -> TrainLog:
        """Take exactly ``steps`` environment steps on ``env``, learning as configured.

        A new ``env`` (another object than the previous call's) starts a fresh episode;
        the same one continues the running episode. The learner keeps the evaluation
        cadence: at every `step` that is a multiple of its config's ``eval_every``
        (counted over all calls, wherever a call ends), after that step's episode end,
        the greedy policy plays one episode on each of ``eval_envs`` and a metrics row
        (`metrics_row`) is logged. The DQN learners evaluate after that step's update,
        the SB3 ones from their callback, before SB3's update of that step. At each
        training episode end ``on_episode_end`` is called; it may switch the env.

        With ``score_episodes`` (only for a class with `scores_episodes`; others raise
        ValueError), ``on_episode_end`` also gets the episode's score: for the DQN
        learners the mean absolute TD error of its transitions, each taken with the
        networks of its step (before that step's update). A learner with
        `scores_episodes` also scores, without being asked, when ``env`` is a curriculum
        env whose teacher needs the score, and hands it over through `episode_scorer`.
        """

    @abstractmethod
    def act(self, obs: np.ndarray) -> np.ndarray:
        """Greedy actions for a batch of observations ``(B, obs_dim)`` -> ``(B,)`` ints."""

    @abstractmethod
    def state_dict(self, *, include_memory: bool = True) -> dict[str, Any]:
        """The learner's state, as `save` writes it: weights, optimizer, exploration,
        counters, generators.

        ``include_memory`` makes it a full checkpoint: also the replay memory and the
        running episode (its observation and return so far), so that training can go on
        exactly as if never stopped. It holds only tensors, numpy arrays and plain data
        (`save` stores the arrays as tensors; `load` reads nothing else back).
        """

    @abstractmethod
    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore what `state_dict` gave, or `load` read back from a file (its numpy
        arrays then tensors). After a full checkpoint, the next `train` call carries on
        the saved episode on the env it is given, which the caller must have rebuilt in
        the same state (see the runner's ``acl_llm.runner.experiment.checkpoint.RecordingEnv``).
        """

    def save(self, path: Path, *, include_memory: bool = False) -> None:
        """Write `state_dict` to ``path`` (a full checkpoint with ``include_memory``)."""
        serial.save(self.state_dict(include_memory=include_memory), path)

    def load(self, path: Path) -> None:
        """Restore what `save` wrote (see `load_state_dict`). The file is read as tensors
        and plain data only (`serial.load`): a file holding anything else, or one that
        is damaged or does not fit this learner, raises `serial.LearnerFileError`
        naming ``path``."""
        state = serial.load(path)
        try:
            self.load_state_dict(state)
        except (KeyError, TypeError, ValueError, RuntimeError, IndexError) as exc:
            if isinstance(exc, serial.LearnerFileError):
                raise
            what = f"{type(exc).__name__}: {exc}" if isinstance(exc, KeyError) else str(exc)
            first = what.strip().splitlines()[0][:200] if what.strip() else type(exc).__name__
            raise serial.LearnerFileError(
                f"{path}: not a saved state of this {type(self).__name__} learner ({first})"
            ) from exc

    def reseed(self, seed: int) -> None:
        """Replace the learner's random generators (exploration, replay sampling) with
        ones seeded from ``seed``, leaving weights, memory and counters as they are: a
        copy then trains on from the same state with other draws (the oracle's repeats).

        A learner class that cannot do so keeps this default, which raises
        NotImplementedError naming it."""
        raise NotImplementedError(f"{type(self).__name__} cannot be reseeded")

    @abstractmethod
    def end_episode(self) -> None:
        """End the running episode where it stands, as training on a new env object does:
        the next `train` starts a fresh episode on the env it is given, and the training
        statistics since the last metrics row carry on. After a full `load`, the saved
        episode is dropped this way (its env was replaced after the save, at a switch)."""

    @property
    @abstractmethod
    def step(self) -> int:
        """Environment steps taken so far, over all environments."""

    def describe(self) -> dict[str, Any]:
        """The learner's configuration, for config.json."""
        return {}
