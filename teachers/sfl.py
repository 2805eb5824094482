"""Sampling For Learnability (Rutherford et al., NeurIPS 2024), on the unit cube.

Written from the paper and its authors' code (its ``get_learnability_set`` and training
batch). SFL alternates two phases:

* **scoring**: ``candidates`` levels are drawn uniformly over the unit cube of the
  parameters and each is played ``rollouts`` episodes in a row. A level's success rate
  ``p`` is the share of those episodes that succeed, and its learnability is
  ``p * (1 - p)``: highest for levels solved half of the time, zero for levels always or
  never solved. The ``buffer_size`` most learnable candidates replace the buffer
  (ties keep the candidates' order).
* **training**: ``train_episodes`` episodes, each on a buffer level drawn uniformly with
  probability ``rho``, on a new uniform level otherwise. Then a new scoring phase.

An episode succeeds when its return reaches ``success_return``, by default the family's
own solved return (`EnvFamily.solved_return`, the return at which the project counts a
test env as mastered). The reference scores its candidates with rollouts of the current
policy that it does not train on; a teacher here only chooses levels, so the scoring
episodes are training episodes too (the learner trains on every episode it plays).

Warm-up: the first scoring phase, ``candidates * rollouts`` episodes (100 by default),
plays uniform levels; the buffer exists from the episode after it.
"""

from __future__ import annotations

from typing import Any, ClassVar, Literal

import numpy as np
from pydantic import Field, model_validator

from acl_llm.envs import EnvParams

from .base import Feedback, Teacher, TeacherConfig


class SflConfig(TeacherConfig):
    candidates: int = Field(25, ge=1, description="levels sampled and scored per scoring phase")
    rollouts: int = Field(4, ge=1, description="episodes played on each candidate to estimate p")
    buffer_size: int = Field(5, ge=1, description="most learnable candidates kept (top K)")
    rho: float = Field(0.5, ge=0, le=1, description="share of training levels from the buffer")
    train_episodes: int = Field(
        200, ge=1, description="training episodes between two scoring phases"
    )
    success_return: float | None = Field(
        None,
        allow_inf_nan=False,
        description="return at which an episode succeeds (default: the family's solved return)",
    )

    @model_validator(mode="after")
    def _fits(self) -> SflConfig:
        if self.buffer_size > self.candidates:
            raise ValueError("buffer_size keeps the top candidates: at most candidates")
        return self


class SflTeacher(Teacher[SflConfig]):
    """Sampling for learnability: scores batches of uniform levels by p(1 - p) and trains on
    the most learnable (warm-up: candidates x rollouts episodes, 100 by default)."""

    decides = "episode"

    #: What the warm-up plays (`warmup_episodes`).
    warmup_what: ClassVar[str] = "uniform candidates, each `rollouts` times, until the first buffer"

    @classmethod
    def warmup_episodes(cls, config: Any, dims: int) -> int:
        """The first scoring phase: ``candidates * rollouts`` episodes before the buffer.

        Args:
            config: the teacher's `SflConfig`.
            dims: the number of parameters (unused: the warm-up does not depend on it).

        Returns:
            The warm-up's length in episodes.
        """
        return int(config.candidates * config.rollouts)

    def __post_init__(self) -> None:
        super().__post_init__()
        dim = len(self.family.space.specs)
        cfg = self.config
        self.success_return = (
            self.family.solved_return if cfg.success_return is None else cfg.success_return
        )
        self._phase: Literal["score", "train"] = "score"
        self._candidates = np.empty((0, dim))
        self._successes = np.zeros(0, dtype=np.int64)
        self._candidate = 0  # index of the candidate being scored
        self._played = 0  # its episodes so far
        self._buffer = np.empty((0, dim))
        self._learnability = np.empty(0)
        self._trained = 0  # training episodes of the current training phase
        self._playing = np.empty(dim)
        self._rounds = 0  # scoring phases completed
        self._from_buffer = 0  # training episodes played on a buffer level

    def initial(self) -> EnvParams:
        self._start_scoring()
        return self._params()

    def next(self, feedback: Feedback) -> EnvParams:
        """Count the episode that ended, then pick the next level.

        Args:
            feedback: the episode's feedback (``episode_return`` is read).

        Returns:
            The parameters of the next episode.
        """
        ret = feedback.require_return("sfl")
        if self._phase == "score":
            self._score(ret >= self.success_return)
        else:
            self._trained += 1
            if self._trained >= self.config.train_episodes:
                self._start_scoring()
            else:
                self._draw_training()
        return self._params()

    def learnability(self) -> np.ndarray:
        """p(1 - p) of the buffer's levels, as last scored (empty before the first buffer)."""
        return self._learnability.copy()

    def _start_scoring(self) -> None:
        cfg = self.config
        self._phase = "score"
        dim = self._candidates.shape[1]
        self._candidates = self.rng.uniform(0.0, 1.0, size=(cfg.candidates, dim))
        self._successes = np.zeros(cfg.candidates, dtype=np.int64)
        self._candidate, self._played = 0, 0
        self._playing = self._candidates[0].copy()

    def _score(self, success: bool) -> None:
        """Record one scoring episode; move to the next candidate, or fill the buffer."""
        cfg = self.config
        self._successes[self._candidate] += int(success)
        self._played += 1
        if self._played < cfg.rollouts:
            return
        self._candidate, self._played = self._candidate + 1, 0
        if self._candidate < cfg.candidates:
            self._playing = self._candidates[self._candidate].copy()
            return
        p = self._successes / cfg.rollouts
        scores = p * (1.0 - p)
        top = np.argsort(-scores, kind="stable")[: cfg.buffer_size]
        self._buffer, self._learnability = self._candidates[top].copy(), scores[top]
        self._rounds += 1
        self._phase, self._trained = "train", 0
        self._draw_training()

    def _draw_training(self) -> None:
        if self.rng.random() < self.config.rho:
            self._playing = self._buffer[int(self.rng.integers(len(self._buffer)))].copy()
            self._from_buffer += 1
        else:
            self._playing = self.rng.uniform(0.0, 1.0, size=self._buffer.shape[1])

    def _params(self) -> EnvParams:
        return self.family.space.from_unit(self._playing)  # type: ignore[return-value]

    def summary(self) -> dict[str, Any]:
        return {
            "scoring_rounds": self._rounds,
            "buffer_episodes": self._from_buffer,
            "buffer_learnability": float(self._learnability.mean()) if self._rounds else None,
        }

    def state_dict(self) -> dict[str, Any]:
        return {
            **super().state_dict(),
            "phase": self._phase,
            "candidates": self._candidates.tolist(),
            "successes": self._successes.tolist(),
            "candidate": self._candidate,
            "played": self._played,
            "buffer": self._buffer.tolist(),
            "learnability": self._learnability.tolist(),
            "trained": self._trained,
            "playing": self._playing.tolist(),
            "rounds": self._rounds,
            "from_buffer": self._from_buffer,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        super().load_state_dict(state)
        dim = self._candidates.shape[1]
        self._phase = state["phase"]
        self._candidates = np.asarray(state["candidates"], dtype=np.float64).reshape(-1, dim)
        self._successes = np.asarray(state["successes"], dtype=np.int64)
        self._candidate, self._played = int(state["candidate"]), int(state["played"])
        self._buffer = np.asarray(state["buffer"], dtype=np.float64).reshape(-1, dim)
        self._learnability = np.asarray(state["learnability"], dtype=np.float64)
        self._trained = int(state["trained"])
        self._playing = np.asarray(state["playing"], dtype=np.float64)
        self._rounds, self._from_buffer = int(state["rounds"]), int(state["from_buffer"])
