"""RIAC: robust intelligent adaptive curiosity (Baranes & Oudeyer 2009).

Written from the paper's description and read beside TeachMyAgent's ``riac.py``. The
unit cube is split into regions, a binary tree of boxes. Every episode's (task, return)
joins each region on the tree path that contains the task; a region keeps its latest
``max_region_size + 1`` pairs. Its absolute learning progress (ALP) is the gap between
the mean return of the older and the newer half of its latest ``alp_window`` returns.
When a leaf overflows it is split in two along one parameter: of ``split_attempts``
random cuts (a random parameter, a uniform threshold) that leave both children at least
``min_region_size`` pairs and ``min_range`` of every parameter's range, the one with the
largest ``n1 * n2 * |ALP1 - ALP2|`` wins; when no cut is valid the leaf drops its oldest
``discard_share`` of pairs instead.

Tasks: a ``mutate_share`` of draws mutates the lowest-return task of a region chosen in
proportion to ALP (Gaussian, ``mutate_std``, clipped to the region); a ``random_share``
are uniform over the cube; the rest are uniform in a region chosen in proportion to ALP
(every region of the tree, or its leaves only with ``leaves_only``).

Assumes nothing but the returns: no expert knowledge, no target distribution.

Differs from the reference: the split score multiplies the children's pair counts as the
paper says (the reference multiplies the length of a two-item list, so its score is
``4 |ALP1 - ALP2|``), and new children start with their own ALP (the reference gives
both the ALPs of its last attempted cut until their next update), and ``mutate_std`` is
in unit coordinates (the reference's 0.1 is in raw units, which depend on the family:
a hundred times the range of MountainCar's force).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
from pydantic import Field

from acl_llm.envs import EnvParams

from .base import Feedback, Teacher, TeacherConfig, TeacherError

#: Cuts tried per attempt to find one that leaves both children enough pairs.
CUT_TRIES = 100


class RiacConfig(TeacherConfig):
    max_region_size: int = Field(200, ge=4, description="pairs a leaf holds before it splits")
    alp_window: int | None = Field(
        None, ge=2, description="latest returns the ALP reads (default: max_region_size)"
    )
    split_attempts: int = Field(50, ge=1, description="random cuts tried per split")
    min_region_size: int | None = Field(
        None, ge=1, description="pairs each child keeps at least (default: max_region_size / 20)"
    )
    min_range: float = Field(
        1 / 6, gt=0, lt=0.5, description="share of every parameter's range a child keeps at least"
    )
    discard_share: float = Field(
        0.25, gt=0, lt=1, description="oldest share of pairs dropped when no cut is valid"
    )
    random_share: float = Field(0.2, ge=0, le=1, description="share of uniform draws")
    mutate_share: float = Field(0.1, ge=0, le=1, description="share of mutated worst tasks")
    mutate_std: float = Field(
        0.1, gt=0, description="std of a mutation, unit coordinates (the reference's: raw units)"
    )
    leaves_only: bool = Field(False, description="draw from leaves only, not every region")


@dataclass
class Region:
    """A box of the unit cube, its latest (task, return) pairs and their ALP."""

    low: list[float]
    high: list[float]
    parent: int | None = None
    children: list[int] = field(default_factory=list)
    tasks: list[list[float]] = field(default_factory=list)
    returns: list[float] = field(default_factory=list)
    alp: float = 0.0

    def contains(self, task: np.ndarray) -> bool:
        return bool(((task >= self.low) & (task <= self.high)).all())


def region_alp(returns: list[float], window: int) -> float:
    """|mean of the older half - mean of the newer half| of the latest ``window`` returns."""
    if len(returns) <= 2:
        return 0.0
    latest = np.asarray(returns[-window:])
    half = len(latest) // 2
    return float(abs(latest[: len(latest) - half].mean() - latest[-half:].mean()))


class RiacTeacher(Teacher[RiacConfig]):
    """Region splitting by learning progress on the unit box; decides at every episode."""

    decides = "episode"

    warmup_what = "one region (uniform draws) until the first split (max_region_size + 1)"

    @classmethod
    def warmup_episodes(cls, config: RiacConfig, dims: int) -> int:
        return config.max_region_size + 1  # the root overflows: the first split, at the earliest

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.config.random_share + self.config.mutate_share > 1:
            raise TeacherError("riac: random_share + mutate_share must not exceed 1")
        dim = len(self.family.space.specs)
        self._regions = [Region([0.0] * dim, [1.0] * dim)]
        self._played = 0

    @property
    def _maxlen(self) -> int:
        return self.config.max_region_size

    def initial(self) -> EnvParams:
        return self._draw()

    def next(self, feedback: Feedback) -> EnvParams:
        self.observe(feedback.params, feedback.require_return("riac"))
        return self._draw()

    def observe(self, params: EnvParams, episode_return: float) -> None:
        """Add the pair to the regions on its path, refresh their ALP, split an overflowing leaf."""
        cfg = self.config
        task = np.clip(self.family.space.to_unit(params), 0.0, 1.0)
        window = cfg.alp_window or self._maxlen
        node: int | None = 0
        while node is not None:
            region = self._regions[node]
            region.tasks = [*region.tasks, task.tolist()][-(self._maxlen + 1) :]
            region.returns = [*region.returns, float(episode_return)][-(self._maxlen + 1) :]
            region.alp = region_alp(region.returns, window)
            inside = [c for c in region.children if self._regions[c].contains(task)]
            if not region.children and len(region.returns) > self._maxlen:
                self._split(node)
            node = inside[0] if inside else None
        self._played += 1

    def _split(self, node: int) -> None:
        cfg = self.config
        region = self._regions[node]
        window = cfg.alp_window or self._maxlen
        min_size = cfg.min_region_size or self._maxlen / 20
        tasks, returns = np.asarray(region.tasks), np.asarray(region.returns)
        best: tuple[float, int, float] | None = None
        for _ in range(cfg.split_attempts):
            for _ in range(CUT_TRIES):  # a cut that leaves both children enough pairs
                dim = int(self.rng.integers(tasks.shape[1]))
                cut = float(self.rng.uniform(region.low[dim], region.high[dim]))
                first = tasks[:, dim] <= cut
                if min(first.sum(), (~first).sum()) >= min_size:
                    break
            else:
                continue
            if min(cut - region.low[dim], region.high[dim] - cut) < cfg.min_range:
                continue
            alps = [region_alp(returns[m].tolist(), window) for m in (first, ~first)]
            score = float(first.sum() * (~first).sum() * abs(alps[0] - alps[1]))
            if best is None or score >= best[0]:
                best = (score, dim, cut)
        if best is None:
            drop = int(self._maxlen * cfg.discard_share)
            region.tasks, region.returns = region.tasks[drop:], region.returns[drop:]
            return
        _, dim, cut = best
        first = tasks[:, dim] <= cut
        for mask, low, high in (
            (first, region.low, [*region.high[:dim], cut, *region.high[dim + 1 :]]),
            (~first, [*region.low[:dim], cut, *region.low[dim + 1 :]], region.high),
        ):
            child = Region(list(low), list(high), parent=node)
            child.tasks = tasks[mask].tolist()
            child.returns = returns[mask].tolist()
            child.alp = region_alp(child.returns, window)
            region.children.append(len(self._regions))
            self._regions.append(child)

    def _draw(self) -> EnvParams:
        cfg = self.config
        mode = self.rng.random()
        dim = len(self._regions[0].low)
        if mode < cfg.mutate_share and self._played:
            region = self._regions[self._pick()]
            if region.returns:
                worst = np.asarray(region.tasks[int(np.argmin(region.returns))])
                task = self.rng.normal(worst, cfg.mutate_std)
                task = np.clip(task, np.asarray(region.low) + 1e-5, np.asarray(region.high) - 1e-5)
            else:
                task = self.rng.uniform(region.low, region.high)
        elif mode < cfg.mutate_share + cfg.random_share:
            task = self.rng.uniform(0.0, 1.0, size=dim)
        else:
            region = self._regions[self._pick()]
            task = self.rng.uniform(region.low, region.high)
        return self.family.space.from_unit(np.clip(task, 0.0, 1.0))  # type: ignore[return-value]

    def _pick(self) -> int:
        """A region (index), drawn in proportion to ALP; uniformly when every ALP is 0."""
        ids = [
            i for i, r in enumerate(self._regions) if not (self.config.leaves_only and r.children)
        ]
        alp = np.array([self._regions[i].alp for i in ids])
        probs = alp / alp.sum() if alp.sum() > 0 else None
        return ids[int(self.rng.choice(len(ids), p=probs))]

    @property
    def regions(self) -> list[tuple[np.ndarray, np.ndarray, float]]:
        """Every region's box (low, high in unit coordinates) and ALP, root first."""
        return [(np.array(r.low), np.array(r.high), r.alp) for r in self._regions]

    def summary(self) -> dict[str, Any]:
        leaves = [r for r in self._regions if not r.children]
        return {"episodes_seen": self._played, "regions": len(self._regions), "leaves": len(leaves)}

    def state_dict(self) -> dict[str, Any]:
        return {
            **super().state_dict(),
            "regions": [asdict(r) for r in self._regions],
            "played": self._played,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        super().load_state_dict(state)
        self._regions = [Region(**r) for r in state["regions"]]
        self._played = int(state["played"])
