"""A learning-progress bandit over a grid of environments.

Written from the descriptions of Teacher-Student Curriculum Learning (Matiisen et al.
2017) and of Kanitscheider et al. 2021 (multi-task curriculum learning in Minecraft),
whose online variant Syllabus implements. The unit cube of the parameters is cut into
``bins`` cells per parameter; each cell's centre is one environment (an arm). At every
episode end the played arm's return, scaled to [0, 1] (`returns.ReturnScale`), updates
two exponential moving averages: a fast one (weight ``ema``) and a slow one that follows
the fast one with the same weight. The learning progress of an arm is the absolute gap
between the two, read through Kanitscheider et al.'s reweighting with ``p_theta``
(0.5: none). Every arm is played once first, in a random order; afterwards an arm is
drawn with probability proportional to the sigmoid of its z-scored progress
(``sampling="sigmoid"``, Kanitscheider et al.) or the arm of largest progress is played
(``"greedy"``, TSCL's epsilon-greedy), and a ``random_share`` of the draws is uniform
over the arms (0.25, Syllabus's ``uniform_prob``, the setting its comparison ran at).
With the sigmoid, arms showing neither progress nor a scaled average above 0 (with a
success signal: never a success) get no share beyond the uniform one, as in Syllabus's
implementation: otherwise a grid of mostly flat arms keeps spreading
its draws over them (their z-scores sit just below 0, their sigmoids near 0.4).
"""

from __future__ import annotations

from typing import Any, Literal

import numpy as np
from pydantic import Field

from acl_llm.envs import EnvParams

from .base import Feedback, Teacher, TeacherError
from .returns import ReturnScale, ScaledReturns

#: Most arms a grid may have (bins ** parameters).
MAX_ARMS = 4096


class LpBanditConfig(ScaledReturns):
    bins: int = Field(3, ge=1, description="cells per parameter: bins ** parameters arms")
    ema: float = Field(0.1, gt=0, le=1, description="weight of a new return in the fast average")
    p_theta: float = Field(
        0.1, gt=0, le=0.5, description="reweighting of scaled returns (0.5: none)"
    )
    sampling: Literal["sigmoid", "greedy"] = Field(
        "sigmoid", description="sigmoid of z-scored progress, or the arm of largest progress"
    )
    random_share: float = Field(
        0.25, ge=0, le=1, description="share of uniform draws (Syllabus's uniform_prob)"
    )


class LpBanditTeacher(Teacher[LpBanditConfig]):
    """Learning progress (fast minus slow average return) over grid cells; per episode."""

    decides = "episode"

    warmup_what = "every arm of the grid played once, in a random order (bins ** parameters)"

    @classmethod
    def warmup_episodes(cls, config: LpBanditConfig, dims: int) -> int:
        return int(config.bins**dims)

    def __post_init__(self) -> None:
        super().__post_init__()
        dim = len(self.family.space.specs)
        n = self.config.bins**dim
        if n > MAX_ARMS:
            raise TeacherError(
                f"lp-bandit: {self.config.bins} bins on {dim} parameters make {n} arms "
                f"(at most {MAX_ARMS}): use fewer bins"
            )
        self._dim, self._n = dim, n
        self._scale = ReturnScale(self.config.return_range)
        self._fast = np.zeros(n)
        self._slow = np.zeros(n)
        self._plays = np.zeros(n, dtype=np.int64)
        self._unplayed = [int(i) for i in self.rng.permutation(n)]

    # -- the grid --------------------------------------------------------------------
    def centre(self, arm: int) -> np.ndarray:
        """The unit-cube centre of ``arm`` (cells numbered with the first parameter slowest)."""
        index = np.unravel_index(arm, (self.config.bins,) * self._dim)
        return (np.asarray(index, dtype=np.float64) + 0.5) / self.config.bins

    def arm_of(self, params: EnvParams) -> int:
        unit = np.clip(self.family.space.to_unit(params), 0.0, 1.0)
        cell = np.minimum((unit * self.config.bins).astype(np.int64), self.config.bins - 1)
        return int(np.ravel_multi_index(tuple(cell), (self.config.bins,) * self._dim))

    # -- the bandit ------------------------------------------------------------------
    def initial(self) -> EnvParams:
        return self._params(self._choose())

    def next(self, feedback: Feedback) -> EnvParams:
        self.observe(feedback.params, feedback.require_return("lp-bandit"))
        return self._params(self._choose())

    def observe(self, params: EnvParams, episode_return: float) -> None:
        """Update the played arm's averages with one return."""
        arm, ret, a = self.arm_of(params), float(episode_return), self.config.ema
        self._scale.see(ret)
        if self._plays[arm] == 0:
            self._fast[arm] = self._slow[arm] = ret
        else:
            self._fast[arm] += a * (ret - self._fast[arm])
            self._slow[arm] += a * (self._fast[arm] - self._slow[arm])
        self._plays[arm] += 1
        if arm in self._unplayed:
            self._unplayed.remove(arm)

    def progress(self) -> np.ndarray:
        """Each arm's learning progress: |reweighted fast - reweighted slow| (scaled returns).

        The averages are kept in return units and scaled when read: an average is linear,
        so scaling it with the range seen now is scaling each return with that range.
        """
        return np.abs(
            self._reweight(self._scale(self._fast)) - self._reweight(self._scale(self._slow))
        )

    def probabilities(self) -> np.ndarray:
        """The draw probabilities of the arms once every arm was played."""
        cfg, lp = self.config, self.progress()
        if cfg.sampling == "greedy":
            best = np.flatnonzero(lp == lp.max())
            p = np.zeros(self._n)
            p[best] = 1.0 / len(best)
        else:  # arms with no progress and nothing above the floor get no share
            live = (lp > 0) | (self._scale(self._fast) > 0)
            live = live if live.any() else np.ones(self._n, dtype=bool)
            part = lp[live]
            std = part.std()
            z = (part - part.mean()) / std if std > 0 else np.zeros(len(part))
            p = np.zeros(self._n)
            p[live] = 1.0 / (1.0 + np.exp(-z))
            p /= p.sum()
        return (1.0 - cfg.random_share) * p + cfg.random_share / self._n

    def _choose(self) -> int:
        if self._unplayed:
            return self._unplayed[0]
        return int(self.rng.choice(self._n, p=self.probabilities()))

    def _reweight(self, p: np.ndarray) -> np.ndarray:
        theta = self.config.p_theta
        out: np.ndarray = p * (1.0 - theta) / (p + theta * (1.0 - 2.0 * p))
        return out

    def _params(self, arm: int) -> EnvParams:
        return self.family.space.from_unit(self.centre(arm))  # type: ignore[return-value]

    # -- reporting and state ---------------------------------------------------------
    def summary(self) -> dict[str, Any]:
        played = self._plays > 0
        return {
            "arms": self._n,
            "arms_played": int(played.sum()),
            "most_played_arm": int(self._plays.argmax()),
        }

    def state_dict(self) -> dict[str, Any]:
        return {
            **super().state_dict(),
            "scale": self._scale.state_dict(),
            "fast": self._fast.tolist(),
            "slow": self._slow.tolist(),
            "plays": self._plays.tolist(),
            "unplayed": list(self._unplayed),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        super().load_state_dict(state)
        self._scale.load_state_dict(state["scale"])
        self._fast = np.asarray(state["fast"], dtype=np.float64)
        self._slow = np.asarray(state["slow"], dtype=np.float64)
        self._plays = np.asarray(state["plays"], dtype=np.int64)
        self._unplayed = [int(i) for i in state["unplayed"]]
