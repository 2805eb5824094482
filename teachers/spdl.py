"""Self-paced deep RL: a Gaussian context distribution moved toward a target under a
performance constraint (Klink et al. 2020, 2021).

Written from the papers' description; TeachMyAgent's self-paced teacher was read for
its defaults. Tasks are drawn from a Gaussian ``p = N(mean, L L^T)`` over the unit cube
of the parameters (draws clipped to the cube). Every ``update_every`` episodes (after
``offset`` episodes), with the tasks drawn since the last update (``c_i`` from the old
distribution ``q``) and their returns scaled to [0, 1] (``R_i``, `returns.ReturnScale`),
the distribution takes the step of the constrained version (Klink et al. 2021):

* if the importance-weighted performance ``J(p) = mean(p(c_i) / q(c_i) * R_i)`` of ``q``
  itself reaches ``delta``: minimise ``KL(p || target)`` subject to ``J(p) >= delta``
  and ``KL(q || p) <= max_kl``;
* otherwise: maximise ``J(p)`` subject to ``KL(q || p) <= max_kl``,

solved with scipy's SLSQP over the mean and the Cholesky factor (log diagonal). The
trust region is KL(old || new), as in Klink et al.'s code (TeachMyAgent's copy,
``_compute_context_kl``). The target is the Gaussian with the mean and covariance of the
uniform distribution over the family's test distribution: a challenge's target region
where it declares one (`envs.challenge.Challenge.target`, e.g. the hard corner of
``mountain-car-target``), else the whole space; the ``target`` option (a box of
parameter ranges; unlisted parameters take their whole range) replaces it. While every
return seen is the same, the scaled returns are all 0 (`returns.ReturnScale`), so the
step maximises performance and never moves toward the target. The start is a Gaussian of
standard deviation ``initial_std`` centred at difficulty ``initial_difficulty`` of every
parameter (the family's "harder" direction; 0 the easiest end).

Our choices, not the papers': the episode return stands in for the value of a context
(the papers use the learner's value function), and ``std_min`` bounds each standard
deviation from below so that the distribution never collapses to a point.
"""

from __future__ import annotations

import logging
from typing import Any

import numpy as np
from pydantic import Field

from acl_llm.envs import EnvParams

from .base import Feedback, Teacher, TeacherError
from .returns import ReturnScale, ScaledReturns

log = logging.getLogger(__name__)


class SpdlConfig(ScaledReturns):
    update_every: int = Field(50, ge=2, description="episodes between two updates")
    offset: int = Field(0, ge=0, description="episodes before the first update")
    max_kl: float = Field(0.1, gt=0, description="KL bound between successive distributions")
    delta: float = Field(0.5, ge=0, le=1, description="scaled return the distribution keeps")
    target: dict[str, tuple[float, float]] = Field(
        default_factory=dict,
        description="parameter -> [low, high] of the target region (default: the test "
        "distribution's: a challenge's target region, else the whole space)",
    )
    initial_difficulty: float = Field(0.1, ge=0, le=1, description="start mean's difficulty")
    initial_std: float = Field(0.1, gt=0, description="start standard deviation (unit cube)")
    std_min: float = Field(0.01, ge=0, description="least standard deviation (unit cube)")


class _KlTo:
    """KL(N(m, L L^T) || N(mean, cov)) for a fixed second Gaussian, from m and L."""

    def __init__(self, mean: np.ndarray, cov: np.ndarray) -> None:
        self.mean, self.inv = mean, np.linalg.inv(cov)
        self.log_det = float(np.linalg.slogdet(cov)[1])

    def __call__(self, m: np.ndarray, chol: np.ndarray) -> float:
        diff = self.mean - m
        log_det0 = 2.0 * float(np.log(np.abs(np.diag(chol))).sum())
        trace = float((self.inv * (chol @ chol.T)).sum())
        return 0.5 * (trace + float(diff @ self.inv @ diff) - len(m) + self.log_det - log_det0)


def kl_from(mean: np.ndarray, cov: np.ndarray, m: np.ndarray, chol: np.ndarray) -> float:
    """KL(N(mean, cov) || N(m, chol chol^T)): from a fixed Gaussian to a moving one."""
    inv_chol = np.linalg.inv(chol)
    inv = inv_chol.T @ inv_chol
    diff = m - mean
    log_det1 = 2.0 * float(np.log(np.abs(np.diag(chol))).sum())
    log_det0 = float(np.linalg.slogdet(cov)[1])
    trace = float((inv * cov).sum())
    return 0.5 * (trace + float(diff @ inv @ diff) - len(m) + log_det1 - log_det0)


def log_pdf(x: np.ndarray, mean: np.ndarray, chol: np.ndarray) -> np.ndarray:
    """Log-density of the rows of ``x`` under N(mean, chol chol^T)."""
    z = np.linalg.solve(chol, (x - mean).T)
    d = len(mean)
    log_det = 2.0 * np.log(np.abs(np.diag(chol))).sum()
    out: np.ndarray = -0.5 * ((z**2).sum(axis=0) + d * np.log(2.0 * np.pi) + log_det)
    return out


class SpdlTeacher(Teacher[SpdlConfig]):
    """A Gaussian over tasks, moved toward the target while returns allow; per episode."""

    decides = "episode"

    warmup_what = "the starting Gaussian until the first update (max(offset, update_every))"

    @classmethod
    def warmup_episodes(cls, config: SpdlConfig, dims: int) -> int:
        return max(config.offset, config.update_every)

    def __post_init__(self) -> None:
        super().__post_init__()
        cfg, space = self.config, self.family.space
        dim = len(space.specs)
        unknown = sorted(set(cfg.target) - set(space.names))
        if unknown:
            raise TeacherError(f"spdl target: unknown parameter(s) {', '.join(unknown)}")
        low, high = np.zeros(dim), np.ones(dim)
        bounds = space.bounds()
        region = dict(cfg.target or self.test_region())
        for i, spec in enumerate(space.specs):
            if spec.name in region:
                lo, hi = region[spec.name]
                if not spec.low <= lo <= hi <= spec.high:
                    raise TeacherError(
                        f"spdl target: {spec.name} [{lo:g}, {hi:g}] must be an ordered "
                        f"range within {spec.interval()}"
                    )
                span = bounds[1][i] - bounds[0][i]
                low[i] = np.clip((lo - bounds[0][i]) / span, 0.0, 1.0)
                high[i] = np.clip((hi - bounds[0][i]) / span, 0.0, 1.0)
        width = np.maximum(high - low, 1e-3)
        self.target_mean = (low + high) / 2.0  # the uniform's mean and covariance
        self.target_cov = np.diag((width / np.sqrt(12.0)) ** 2)
        level = np.full(dim, cfg.initial_difficulty)
        self._mean = np.clip(space.to_unit(space.from_difficulty(level)), 0.0, 1.0)
        self._chol = np.eye(dim) * cfg.initial_std
        self._lower, self._diag = np.tril_indices(dim, -1), np.diag_indices(dim)
        self._to_target = _KlTo(self.target_mean, self.target_cov)
        self._scale = ReturnScale(cfg.return_range)
        self._contexts = np.empty((0, dim))  # drawn since the last update (unclipped)
        self._returns = np.empty(0)
        self._drawn = np.empty(dim)
        self._episodes = 0
        self._updates = 0

    def test_region(self) -> dict[str, tuple[float, float]]:
        """The region the family's test set is drawn from: a challenge's target region, or
        {} (the whole space)."""
        challenge = self.family.challenge
        target = challenge.target if challenge is not None else None
        return {k: (float(a), float(b)) for k, (a, b) in (target or {}).items()}

    @property
    def mean(self) -> np.ndarray:
        return self._mean.copy()

    @property
    def cov(self) -> np.ndarray:
        return self._chol @ self._chol.T

    def target_kl(self) -> float:
        """KL(current distribution || target)."""
        return self._to_target(self._mean, self._chol)

    def initial(self) -> EnvParams:
        return self._draw()

    def next(self, feedback: Feedback) -> EnvParams:
        self.observe(feedback.require_return("spdl"))
        return self._draw()

    def observe(self, episode_return: float) -> None:
        """Record the return of the task drawn last; update the distribution when due."""
        cfg = self.config
        self._scale.see(episode_return)
        self._contexts = np.vstack([self._contexts, self._drawn])
        self._returns = np.append(self._returns, float(episode_return))
        self._episodes += 1
        if self._episodes >= cfg.offset and len(self._returns) >= cfg.update_every:
            self._update()
            self._contexts, self._returns = self._contexts[:0], self._returns[:0]

    # -- the constrained step ----------------------------------------------------------
    def _unpack(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        d = len(self._mean)
        chol = np.zeros((d, d))
        chol[self._lower] = x[2 * d :]
        chol[self._diag] = np.exp(x[d : 2 * d])
        return x[:d], chol

    def _pack(self, mean: np.ndarray, chol: np.ndarray) -> np.ndarray:
        return np.concatenate([mean, np.log(np.diag(chol)), chol[self._lower]])

    def _update(self) -> None:
        cfg = self.config
        c, r = self._contexts, self._scale(self._returns)
        old_mean, old_chol = self._mean, self._chol
        old_log_q, old_cov = log_pdf(c, old_mean, old_chol), self.cov

        def perf(x: np.ndarray) -> float:
            m, ch = self._unpack(x)
            w = np.exp(np.clip(log_pdf(c, m, ch) - old_log_q, -50.0, 50.0))
            return float(np.mean(w * r))

        def step_kl(x: np.ndarray) -> float:  # KL(old || new), Klink et al.'s trust region
            m, ch = self._unpack(x)
            return kl_from(old_mean, old_cov, m, ch)

        def target_kl(x: np.ndarray) -> float:
            return self._to_target(*self._unpack(x))

        trust = {"type": "ineq", "fun": lambda x: cfg.max_kl - step_kl(x)}
        if float(r.mean()) >= cfg.delta:
            keep = {"type": "ineq", "fun": lambda x: perf(x) - cfg.delta}
            objective, constraints = target_kl, [trust, keep]
        else:
            objective, constraints = (lambda x: -perf(x)), [trust]
        x0 = self._pack(old_mean, old_chol)
        d = len(old_mean)
        log_std = (np.log(max(cfg.std_min, 1e-3)), np.log(2.0))
        bounds = [(-1.0, 2.0)] * d + [log_std] * d + [(-2.0, 2.0)] * (len(x0) - 2 * d)
        from scipy import optimize  # here, not at import: ``runner list`` needs no scipy

        result = optimize.minimize(
            objective,
            np.clip(x0, [b[0] for b in bounds], [b[1] for b in bounds]),
            method="SLSQP",
            bounds=bounds,
            constraints=constraints,
            options={"maxiter": 100},
        )
        x = result.x
        if not np.all(np.isfinite(x)) or step_kl(x) > 1.5 * cfg.max_kl:
            log.debug("spdl: step refused (%s); distribution kept", result.message)
            return
        mean, chol = self._unpack(x)
        std = np.sqrt(np.diag(chol @ chol.T))
        if cfg.std_min > 0 and (std < cfg.std_min).any():  # scale rows up to the floor
            chol = chol * (np.maximum(std, cfg.std_min) / std)[:, None]
        self._mean, self._chol = mean, chol
        self._updates += 1

    def _draw(self) -> EnvParams:
        z = self.rng.standard_normal(len(self._mean))
        self._drawn = self._mean + self._chol @ z
        return self.family.space.from_unit(np.clip(self._drawn, 0.0, 1.0))  # type: ignore[return-value]

    # -- reporting and state -----------------------------------------------------------
    def summary(self) -> dict[str, Any]:
        return {
            "updates": self._updates,
            "mean": self._mean.tolist(),
            "std": np.sqrt(np.diag(self.cov)).tolist(),
            "target_kl": self.target_kl(),
        }

    def state_dict(self) -> dict[str, Any]:
        return {
            **super().state_dict(),
            "mean": self._mean.tolist(),
            "chol": self._chol.tolist(),
            "scale": self._scale.state_dict(),
            "contexts": self._contexts.tolist(),
            "returns": self._returns.tolist(),
            "drawn": self._drawn.tolist(),
            "episodes": self._episodes,
            "updates": self._updates,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        super().load_state_dict(state)
        dim = len(self._mean)
        self._mean = np.asarray(state["mean"], dtype=np.float64)
        self._chol = np.asarray(state["chol"], dtype=np.float64).reshape(dim, dim)
        self._scale.load_state_dict(state["scale"])
        self._contexts = np.asarray(state["contexts"], dtype=np.float64).reshape(-1, dim)
        self._returns = np.asarray(state["returns"], dtype=np.float64)
        self._drawn = np.asarray(state["drawn"], dtype=np.float64)
        self._episodes = int(state["episodes"])
        self._updates = int(state["updates"])
