"""Prioritized Level Replay over sampled parameter vectors (Jiang et al. 2021).

Written from the paper's description and the level-sampling ideas Syllabus implements
for an unbounded level space. A level is a point of the unit cube of the parameters. At
every episode end the teacher either replays a level of its buffer or proposes a new one
(uniform over the cube). Once the filled share of the buffer reaches ``rho`` (default
1.0, Syllabus's: only a full buffer is replayed from), it replays with probability
``min(filled share, replay_prob)`` (the "proportionate" schedule); before, every level is
new. A replayed level is drawn from

    P = (1 - staleness_coef) * P_score + staleness_coef * P_staleness,

where ``P_score`` is rank prioritisation (the level of rank r, 1 for the highest score,
weighs ``r ** (-1 / temperature)``) and ``P_staleness`` is proportional to the replay
draws since a level was last replayed or entered the buffer (as Syllabus's task sampler
counts staleness for an unbounded level space: the draws of new levels do not count).
A level's score is the learner's score of its last episode
(``Feedback.episode_score``: for DQN the mean absolute TD error of the episode's
transitions), blended into a replayed level's score with weight ``score_ema``. A new
level enters the buffer while it has room, and afterwards replaces the lowest-scoring
level when it scores higher. The teacher needs that learner score (`needs_score`).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from pydantic import Field

from acl_llm.envs import EnvParams

from .base import Feedback, Teacher, TeacherConfig, TeacherError


class PlrConfig(TeacherConfig):
    buffer_size: int = Field(64, ge=1, description="levels kept for replay")
    replay_prob: float = Field(0.5, ge=0, le=1, description="replay probability once filled")
    temperature: float = Field(0.1, gt=0, description="rank prioritisation: rank**(-1/T)")
    staleness_coef: float = Field(0.1, ge=0, le=1, description="weight of staleness in draws")
    rho: float = Field(
        1.0, ge=0, le=1, description="filled share of the buffer before any replay (1: full)"
    )
    score_ema: float = Field(1.0, gt=0, le=1, description="weight of a new score on a replay")


class PlrTeacher(Teacher[PlrConfig]):
    """A buffer of levels replayed by rank of the learner's score and staleness."""

    decides = "episode"

    warmup_what = "new uniform levels only, until rho of the buffer is filled"

    @classmethod
    def warmup_episodes(cls, config: PlrConfig, dims: int) -> int:
        return max(1, math.ceil(config.rho * config.buffer_size))  # new levels only

    def __post_init__(self) -> None:
        super().__post_init__()
        dim = len(self.family.space.specs)
        self._levels = np.empty((0, dim))  # the buffer, in unit-cube coordinates
        self._scores = np.empty(0)
        self._last_drawn = np.empty(0, dtype=np.int64)  # replay count at a level's last draw
        self._draws = 0
        self._playing: np.ndarray = np.empty(dim)  # the level proposed last
        self._replayed: int | None = None  # its buffer index when it was a replay
        self._replays = 0

    def needs_score(self) -> bool:
        return True

    def initial(self) -> EnvParams:
        return self._draw()

    def next(self, feedback: Feedback) -> EnvParams:
        if feedback.episode_score is None:
            raise TeacherError(
                "plr ranks levels by the learner's score of each episode, and this "
                "learner reports none (Feedback.episode_score): use a DQN learner"
            )
        self.observe(feedback.episode_score)
        return self._draw()

    def observe(self, score: float) -> None:
        """Score the level played last: update a replayed one, or offer a new one."""
        score = float(score)
        if self._replayed is not None:
            i, a = self._replayed, self.config.score_ema
            self._scores[i] += a * (score - self._scores[i])
        elif len(self._scores) < self.config.buffer_size:
            self._levels = np.vstack([self._levels, self._playing])
            self._scores = np.append(self._scores, score)
            self._last_drawn = np.append(self._last_drawn, self._replays)
        else:
            worst = int(np.argmin(self._scores))
            if score > self._scores[worst]:
                self._levels[worst], self._scores[worst] = self._playing, score
                self._last_drawn[worst] = self._replays

    def replay_probabilities(self) -> np.ndarray:
        """P over the buffer's levels: rank-prioritised scores blended with staleness."""
        cfg, n = self.config, len(self._scores)
        order = np.argsort(-self._scores, kind="stable")
        ranks = np.empty(n)
        ranks[order] = np.arange(1, n + 1)
        p_score = ranks ** (-1.0 / cfg.temperature)
        p_score /= p_score.sum()
        stale = (self._replays - self._last_drawn).astype(np.float64)
        p_stale = stale / stale.sum() if stale.sum() > 0 else np.full(n, 1.0 / n)
        return (1.0 - cfg.staleness_coef) * p_score + cfg.staleness_coef * p_stale

    def _draw(self) -> EnvParams:
        cfg, n = self.config, len(self._scores)
        self._draws += 1
        filled = n / cfg.buffer_size
        if n and filled >= cfg.rho and self.rng.random() < min(filled, cfg.replay_prob):
            i = int(self.rng.choice(n, p=self.replay_probabilities()))
            self._replayed, self._playing = i, self._levels[i].copy()
            self._replays += 1
            self._last_drawn[i] = self._replays
        else:
            self._replayed = None
            self._playing = self.rng.uniform(0.0, 1.0, size=self._levels.shape[1])
        return self.family.space.from_unit(self._playing)  # type: ignore[return-value]

    def summary(self) -> dict[str, Any]:
        return {"levels": len(self._scores), "draws": self._draws, "replays": self._replays}

    def state_dict(self) -> dict[str, Any]:
        return {
            **super().state_dict(),
            "levels": self._levels.tolist(),
            "scores": self._scores.tolist(),
            "last_drawn": self._last_drawn.tolist(),
            "draws": self._draws,
            "playing": self._playing.tolist(),
            "replayed": self._replayed,
            "replays": self._replays,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        super().load_state_dict(state)
        dim = self._levels.shape[1]
        self._levels = np.asarray(state["levels"], dtype=np.float64).reshape(-1, dim)
        self._scores = np.asarray(state["scores"], dtype=np.float64)
        self._last_drawn = np.asarray(state["last_drawn"], dtype=np.int64)
        self._draws = int(state["draws"])
        self._playing = np.asarray(state["playing"], dtype=np.float64)
        self._replayed = state["replayed"]
        self._replays = int(state["replays"])
