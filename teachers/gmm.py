"""A small Gaussian mixture model fitted by expectation-maximisation, in numpy.

Enough for ALP-GMM: full or diagonal covariances, a seeded start (k-means clusters or
random points), model selection by AIC or BIC over a range of component counts, sampling,
and a JSON-friendly state.
"""

from __future__ import annotations

import warnings
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from pydantic import Field, model_validator

from .base import TeacherConfig

#: How EM starts: from k-means clusters, or from random data points.
Init = Literal["kmeans", "random"]


class MixtureConfig(TeacherConfig):
    """The settings of a teacher that refits a mixture every ``fit_every`` episodes and
    draws uniform tasks before the first fit and for a ``random_share`` after it."""

    bootstrap: int = Field(250, ge=1, description="uniform episodes before the first fit")
    fit_every: int = Field(250, ge=1, description="episodes between two fits")
    random_share: float = Field(0.2, ge=0, le=1, description="share of uniform draws")
    k_min: int = Field(2, ge=1, description="fewest mixture components tried")
    k_max: int = Field(10, ge=1, description="most mixture components tried")
    criterion: Literal["aic", "bic"] = Field("aic", description="picks the component count")
    em_iterations: int = Field(100, ge=1, description="EM iterations per fit at most")
    init: Init = Field("kmeans", description="EM's start: k-means clusters or random points")

    @model_validator(mode="after")
    def _k_range(self) -> MixtureConfig:
        if self.k_min > self.k_max:
            raise ValueError(f"k_min ({self.k_min}) must not exceed k_max ({self.k_max})")
        return self


@dataclass
class GaussianMixture:
    """``weights`` (k,), ``means`` (k, d), ``covs`` (k, d, d); diagonal ones stay diagonal."""

    weights: np.ndarray
    means: np.ndarray
    covs: np.ndarray
    diagonal: bool = False

    @property
    def k(self) -> int:
        return len(self.weights)

    def component_log_prob(self, x: np.ndarray) -> np.ndarray:
        """``log(weight_j * N(x_i; mean_j, cov_j))`` for every point and component: (n, k)."""
        d = x.shape[1]
        chol = np.linalg.cholesky(self.covs)  # (k, d, d)
        diff = x[None, :, :] - self.means[:, None, :]  # (k, n, d)
        z = np.linalg.solve(chol, diff.transpose(0, 2, 1))  # (k, d, n)
        maha = (z**2).sum(axis=1)  # (k, n)
        log_det = 2.0 * np.log(np.diagonal(chol, axis1=1, axis2=2)).sum(axis=1)  # (k,)
        log_norm = -0.5 * (d * np.log(2.0 * np.pi) + log_det)
        return (np.log(self.weights)[:, None] + log_norm[:, None] - 0.5 * maha).T

    def log_likelihood(self, x: np.ndarray) -> float:
        """Total log-likelihood of the points ``x`` (n, d)."""
        return float(_logsumexp(self.component_log_prob(x)).sum())

    def n_params(self) -> int:
        d = self.means.shape[1]
        cov = d if self.diagonal else d * (d + 1) // 2
        return (self.k - 1) + self.k * d + self.k * cov

    def score(self, x: np.ndarray, criterion: Literal["aic", "bic"]) -> float:
        """AIC or BIC of the model on ``x``; lower is better."""
        penalty = 2.0 if criterion == "aic" else np.log(len(x))
        return -2.0 * self.log_likelihood(x) + penalty * self.n_params()

    def to_dict(self) -> dict[str, Any]:
        return {
            "weights": self.weights.tolist(),
            "means": self.means.tolist(),
            "covs": self.covs.tolist(),
            "diagonal": self.diagonal,
        }

    @classmethod
    def from_dict(cls, state: dict[str, Any]) -> GaussianMixture:
        return cls(
            np.asarray(state["weights"], dtype=np.float64),
            np.asarray(state["means"], dtype=np.float64),
            np.asarray(state["covs"], dtype=np.float64),
            bool(state["diagonal"]),
        )


def fit(
    x: np.ndarray,
    k: int,
    rng: np.random.Generator,
    *,
    diagonal: bool = False,
    max_iter: int = 100,
    tol: float = 1e-4,
    reg: float = 1e-6,
    init: Init = "kmeans",
) -> GaussianMixture:
    """EM from a start chosen by ``init``.

    ``"kmeans"``: k-means (k-means++ seeding, `scipy.cluster.vq.kmeans2`) labels the
    points, and the first mixture is the M-step of those hard assignments (each
    component starts on its cluster). ``"random"``: ``k`` distinct data points as means,
    each with the covariance of all the data.

    ``reg`` is added to every covariance's diagonal so a component on identical points
    stays a proper Gaussian. Stops when the mean log-likelihood rises by less than ``tol``.
    """
    x = np.asarray(x, dtype=np.float64)
    n, d = x.shape
    if not 1 <= k <= n:
        raise ValueError(f"cannot fit {k} components on {n} points")
    if init == "kmeans":
        gmm = _m_step(x, np.eye(k)[_kmeans_labels(x, k, rng)], diagonal, reg)
    else:
        start_cov = np.atleast_2d(np.cov(x, rowvar=False)) if n > 1 else np.eye(d)
        start_cov = _shape_cov(start_cov, diagonal) + reg * np.eye(d)
        gmm = GaussianMixture(
            np.full(k, 1.0 / k),
            x[rng.choice(n, size=k, replace=False)].copy(),
            np.repeat(start_cov[None], k, axis=0),
            diagonal,
        )
    previous = -np.inf
    for _ in range(max_iter):
        log_p = gmm.component_log_prob(x)  # E-step
        total = _logsumexp(log_p)
        resp = np.exp(log_p - total[:, None])
        mean_ll = float(total.mean())
        gmm = _m_step(x, resp, diagonal, reg)
        if mean_ll - previous < tol:
            break
        previous = mean_ll
    return gmm


def _m_step(x: np.ndarray, resp: np.ndarray, diagonal: bool, reg: float) -> GaussianMixture:
    """The mixture that maximises the expected log-likelihood under ``resp`` (n, k)."""
    d = x.shape[1]
    nk = resp.sum(axis=0) + 10.0 * np.finfo(np.float64).eps
    means = (resp.T @ x) / nk[:, None]
    diff = x[None, :, :] - means[:, None, :]
    covs = np.einsum("kn,kni,knj->kij", resp.T, diff, diff) / nk[:, None, None]
    covs = np.stack([_shape_cov(c, diagonal) for c in covs]) + reg * np.eye(d)
    return GaussianMixture(nk / nk.sum(), means, covs, diagonal)


def _kmeans_labels(x: np.ndarray, k: int, rng: np.random.Generator) -> np.ndarray:
    """The cluster of every point under k-means with k-means++ seeding."""
    from scipy.cluster.vq import kmeans2  # here, not at import: ``runner list`` needs none

    with warnings.catch_warnings():  # an empty cluster is a component of weight ~0
        warnings.simplefilter("ignore", UserWarning)
        _, labels = kmeans2(x, k, minit="++", rng=rng)
    return np.asarray(labels)


def select(
    x: np.ndarray,
    ks: Iterable[int],
    rng: np.random.Generator,
    *,
    criterion: Literal["aic", "bic"] = "aic",
    diagonal: bool = False,
    max_iter: int = 100,
    init: Init = "kmeans",
) -> GaussianMixture:
    """The best-scoring fit over the component counts ``ks``.

    Only counts that leave every component enough points for a proper covariance
    (`points_per_component`) are tried; with one point each, the likelihood grows
    without bound and AIC/BIC would always pick the most components.
    """
    ks = [k for k in ks if k * points_per_component(x.shape[1], diagonal) <= len(x)]
    if not ks:
        raise ValueError(f"too few points ({len(x)}) for any of the component counts")
    fits = [fit(x, k, rng, diagonal=diagonal, max_iter=max_iter, init=init) for k in ks]
    return min(fits, key=lambda g: g.score(x, criterion))


def points_per_component(dim: int, diagonal: bool) -> int:
    """Points one component needs on average: dim + 1 for a full covariance, 2 for a diagonal."""
    return 2 if diagonal else dim + 1


def _shape_cov(cov: np.ndarray, diagonal: bool) -> np.ndarray:
    return np.diag(np.diag(cov)) if diagonal else 0.5 * (cov + cov.T)


def _logsumexp(a: np.ndarray) -> np.ndarray:
    top = a.max(axis=1)
    return top + np.log(np.exp(a - top[:, None]).sum(axis=1))
