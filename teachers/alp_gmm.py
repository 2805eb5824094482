"""ALP-GMM: draw tasks where the absolute learning progress is high (Portelas et al. 2019).

Written from the paper's description. After every episode the teacher measures the
absolute learning progress (ALP) of the task just played: the gap between its return
and the return of the nearest task played before (nearest in the parameter space scaled
to the unit cube). Every ``fit_every`` episodes it fits Gaussian mixtures to the latest
(scaled parameters, ALP) points for each component count in ``k_min..k_max`` and keeps
the one with the best AIC (or BIC). A new task comes from one component, chosen with
probability proportional to its mean ALP: its parameter part is sampled and clipped to
the cube. Before the first fit (the ``bootstrap`` episodes), and for a ``random_share``
of the draws afterwards, tasks are uniform over the space.

EM starts from k-means clusters and the ALP column is fitted as measured, as in the
reference (TeachMyAgent's ``alp_gmm.py``, scikit-learn's mixture): k-means then
separates points mostly by ALP, so the first fit already has components of high ALP.
Both matter early: on the synthetic student of ``docs/teachers/comparison.md`` (20
seeds), the share of tasks drawn in the learnable region over the 250 episodes after
the first fit is .75 so (the reference's: .74), .66 with the ALP column divided by its
largest value in the window (``scale_alp``, this module's earlier choice), .61 with that
and a start from random points (``init="random"``, the earlier start).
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


class AlpGmmConfig(gmm.MixtureConfig):
    window: int = Field(250, ge=2, description="latest (params, ALP) points a fit uses")
    diagonal: bool = Field(False, description="diagonal instead of full covariances")
    scale_alp: bool = Field(False, description="divide the ALP column by its max before fits")


class AlpGmmTeacher(Teacher[AlpGmmConfig]):
    """Absolute learning progress with Gaussian mixtures; decides at every episode."""

    decides = "episode"

    warmup_what = "uniform draws until the first mixture fit (bootstrap)"

    @classmethod
    def warmup_episodes(cls, config: AlpGmmConfig, dims: int) -> int:
        return config.bootstrap

    def __post_init__(self) -> None:
        super().__post_init__()
        dim = len(self.family.space.specs)
        self._tasks = np.empty((0, dim))  # every task played, scaled to the unit cube
        self._returns = np.empty(0)  # and its episode return
        self._points = np.empty((0, dim + 1))  # latest (task, ALP) points, at most `window`
        self._gmm: gmm.GaussianMixture | None = None
        self._fits = 0

    def initial(self) -> EnvParams:
        return self._draw()

    def next(self, feedback: Feedback) -> EnvParams:
        self.observe(feedback.params, feedback.require_return("alp-gmm"))
        return self._draw()

    def observe(self, params: EnvParams, episode_return: float) -> float:
        """Record one episode; returns its ALP and refits when one is due."""
        cfg = self.config
        task = self._unit(params)
        alp = 0.0
        if len(self._tasks):
            nearest = int(np.argmin(((self._tasks - task) ** 2).sum(axis=1)))
            alp = abs(float(episode_return) - float(self._returns[nearest]))
        self._tasks = np.vstack([self._tasks, task])
        self._returns = np.append(self._returns, float(episode_return))
        self._points = np.vstack([self._points, np.append(task, alp)])[-cfg.window :]
        played = len(self._returns)
        if played >= cfg.bootstrap and (played - cfg.bootstrap) % cfg.fit_every == 0:
            self._fit()
        return alp

    def _fit(self) -> None:
        cfg = self.config
        x = self._points.copy()
        if len(x) < cfg.k_min * gmm.points_per_component(x.shape[1], cfg.diagonal):
            log.debug(
                "alp-gmm: %d points are too few for %d components; fit skipped", len(x), cfg.k_min
            )
            return
        top = x[:, -1].max()
        if cfg.scale_alp and top > 0:
            x[:, -1] /= top
        self._gmm = gmm.select(
            x,
            range(cfg.k_min, cfg.k_max + 1),
            self.rng,
            criterion=cfg.criterion,
            diagonal=cfg.diagonal,
            max_iter=cfg.em_iterations,
            init=cfg.init,
        )
        self._fits += 1

    def _draw(self) -> EnvParams:
        dim = len(self.family.space.specs)
        model = self._gmm
        if model is None or self.rng.random() < self.config.random_share:
            task = self.rng.uniform(0.0, 1.0, size=dim)
        else:
            alp = np.clip(model.means[:, -1], 0.0, None)
            probs = alp / alp.sum() if alp.sum() > 0 else model.weights
            j = int(self.rng.choice(model.k, p=probs))
            task = self.rng.multivariate_normal(model.means[j, :dim], model.covs[j, :dim, :dim])
        return self.family.space.from_unit(np.clip(task, 0.0, 1.0))  # type: ignore[return-value]

    def _unit(self, params: EnvParams) -> np.ndarray:
        return np.clip(self.family.space.to_unit(params), 0.0, 1.0)

    def summary(self) -> dict[str, Any]:
        return {
            "episodes_seen": len(self._returns),
            "gmm_fits": self._fits,
            "gmm_components": self._gmm.k if self._gmm else 0,
        }

    def state_dict(self) -> dict[str, Any]:
        return {
            **super().state_dict(),
            "tasks": self._tasks.tolist(),
            "returns": self._returns.tolist(),
            "points": self._points.tolist(),
            "gmm": self._gmm.to_dict() if self._gmm else None,
            "fits": self._fits,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        super().load_state_dict(state)
        dim = len(self.family.space.specs)
        self._tasks = np.asarray(state["tasks"], dtype=np.float64).reshape(-1, dim)
        self._returns = np.asarray(state["returns"], dtype=np.float64)
        self._points = np.asarray(state["points"], dtype=np.float64).reshape(-1, dim + 1)
        self._gmm = gmm.GaussianMixture.from_dict(state["gmm"]) if state["gmm"] else None
        self._fits = int(state["fits"])
