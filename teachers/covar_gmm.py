"""Covar-GMM: Gaussian mixtures over task, time and return (Moulin-Frier et al. 2014).

Written from the paper's description and read beside TeachMyAgent's ``covar_gmm.py``.
Every episode adds a point (task on the unit cube, time, return), where time is the
episode's position in the current batch of ``fit_every`` episodes, in [0, 1). After
the ``bootstrap`` episodes and every ``fit_every`` episodes from then on (as ALP-GMM),
mixtures with ``k_min..k_max`` components are fitted to the latest ``fit_every`` points
(EM in numpy, `teachers/gmm.py`, from k-means) and the best by AIC (or BIC) is kept.
A component's learning progress is the covariance of time and return inside it:
positive when returns rise over the batch (its absolute value with ``absolute_lp``).
New tasks come from a component drawn in proportion to it, the task part of a sample
clipped to the cube; during the first ``bootstrap`` episodes and for a
``random_share`` of the draws afterwards, tasks are uniform.

Assumes nothing but the returns: no expert knowledge, no target distribution.

Our choice, not the reference's: before fitting, the return column is scaled to [0, 1]
over the points fitted (an affine change, which leaves a full-covariance mixture's fit
the same but makes the k-means start weigh return like the other columns), and a
``bootstrap`` shorter than ``fit_every`` is honoured (the reference requires it to be at
least ``fit_every``): the first fit comes at episode ``bootstrap``, on the points so far,
and batches are counted from there.
"""

from __future__ import annotations

import logging
from typing import Any

import numpy as np
from pydantic import Field

from acl_llm.envs import EnvParams

from . import gmm
from .base import Feedback, Teacher

log = logging.getLogger(__name__)


class CovarGmmConfig(gmm.MixtureConfig):
    absolute_lp: bool = Field(False, description="|cov(time, return)| instead of its positive part")


class CovarGmmTeacher(Teacher[CovarGmmConfig]):
    """Sampling where return grows with time inside a mixture component; per episode."""

    decides = "episode"

    warmup_what = "uniform draws until the first mixture fit (bootstrap)"

    @classmethod
    def warmup_episodes(cls, config: CovarGmmConfig, dims: int) -> int:
        return config.bootstrap

    def __post_init__(self) -> None:
        super().__post_init__()
        dim = len(self.family.space.specs)
        self._points = np.empty((0, dim + 2))  # latest (task, time, return), at most fit_every
        self._played = 0
        self._gmm: gmm.GaussianMixture | None = None
        self._fits = 0

    def initial(self) -> EnvParams:
        return self._draw()

    def next(self, feedback: Feedback) -> EnvParams:
        self.observe(feedback.params, feedback.require_return("covar-gmm"))
        return self._draw()

    def observe(self, params: EnvParams, episode_return: float) -> None:
        """Record one episode; refits when a batch ends after the bootstrap."""
        cfg = self.config
        task = np.clip(self.family.space.to_unit(params), 0.0, 1.0)
        time = ((self._played - cfg.bootstrap) % cfg.fit_every) / cfg.fit_every
        point = np.concatenate([task, [time, float(episode_return)]])
        self._points = np.vstack([self._points, point])[-cfg.fit_every :]
        self._played += 1
        due = self._played - cfg.bootstrap
        if due >= 0 and due % cfg.fit_every == 0:
            self._fit()

    def _fit(self) -> None:
        cfg = self.config
        x = self._points.copy()
        if len(x) < cfg.k_min * gmm.points_per_component(x.shape[1], False):
            log.debug("covar-gmm: %d points are too few for %d components", len(x), cfg.k_min)
            return
        low, high = x[:, -1].min(), x[:, -1].max()
        x[:, -1] = (x[:, -1] - low) / (high - low) if high > low else 0.0
        self._gmm = gmm.select(
            x,
            range(cfg.k_min, cfg.k_max + 1),
            self.rng,
            criterion=cfg.criterion,
            max_iter=cfg.em_iterations,
            init=cfg.init,
        )
        self._fits += 1

    def progress(self) -> np.ndarray:
        """Each component's learning progress: cov(time, return), positive part or absolute."""
        if self._gmm is None:
            return np.empty(0)
        cov = self._gmm.covs[:, -2, -1]
        lp: np.ndarray = np.abs(cov) if self.config.absolute_lp else np.clip(cov, 0.0, None)
        return lp

    def _draw(self) -> EnvParams:
        dim = len(self.family.space.specs)
        model = self._gmm
        if model is None or self.rng.random() < self.config.random_share:
            task = self.rng.uniform(0.0, 1.0, size=dim)
        else:
            lp = self.progress()
            probs = lp / lp.sum() if lp.sum() > 0 else None
            j = int(self.rng.choice(model.k, p=probs))
            task = self.rng.multivariate_normal(model.means[j], model.covs[j])[:dim]
        return self.family.space.from_unit(np.clip(task, 0.0, 1.0))  # type: ignore[return-value]

    def summary(self) -> dict[str, Any]:
        return {
            "episodes_seen": self._played,
            "gmm_fits": self._fits,
            "gmm_components": self._gmm.k if self._gmm else 0,
        }

    def state_dict(self) -> dict[str, Any]:
        return {
            **super().state_dict(),
            "points": self._points.tolist(),
            "played": self._played,
            "gmm": self._gmm.to_dict() if self._gmm else None,
            "fits": self._fits,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        super().load_state_dict(state)
        dim = len(self.family.space.specs)
        self._points = np.asarray(state["points"], dtype=np.float64).reshape(-1, dim + 2)
        self._played = int(state["played"])
        self._gmm = gmm.GaussianMixture.from_dict(state["gmm"]) if state["gmm"] else None
        self._fits = int(state["fits"])
