"""ADR: automatic domain randomization (OpenAI et al. 2019, "Solving Rubik's Cube").

Written from the paper's description and read beside TeachMyAgent's ``adr.py``. Tasks
are drawn uniformly from a box of the unit cube that starts as one point, ``initial``
(default: the family's easiest parameters). With probability ``boundary_p`` one
parameter of the draw is set to a bound of the box instead (boundary sampling). The
returns of the episodes played at each bound are queued; when a queue holds
``queue_len`` returns, their mean decides: at least ``high_return``, the box widens at
that bound by ``step`` (a share of the parameter's range); at most ``low_return``, it
narrows there; then the queue starts again. A parameter sits at a bound when its unit
value equals the bound's, so while the box is one point every episode counts at every
bound, as in the reference.

Assumes expert knowledge: a starting point the learner can master, and two return
thresholds (default: the family's solved return and its low return).

A boundary draw picks either bound of the parameter at random, as the reference does,
while at least one of its two bounds is inside the space; a parameter whose box spans its
whole range gets no boundary draw. So a bound at the space's edge still gets returns
while the other can move, and shrinks inward when they are poor. A move is counted in
``bound_moves`` only when the bound changed (clipping to the space or to the other bound
can cancel it).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from pydantic import Field, ValidationError

from acl_llm.envs import EnvParams

from .base import Feedback, Teacher, TeacherConfig, TeacherError

#: Unit values closer than this to a bound count as at that bound.
AT_BOUND = 1e-9


class AdrConfig(TeacherConfig):
    initial: dict[str, float] = Field(
        default_factory=dict,
        description="parameter name -> starting value; unlisted ones start at their easiest",
    )
    step: float = Field(0.05, gt=0, le=1, description="bound move, as a share of the range")
    boundary_p: float = Field(0.5, ge=0, le=1, description="share of draws set to a bound")
    queue_len: int = Field(10, ge=1, description="returns at a bound before it moves")
    high_return: float | None = Field(
        None, description="mean return that widens a bound (default: the family's solved return)"
    )
    low_return: float | None = Field(
        None, description="mean return that narrows a bound (default: the family's low return)"
    )


class AdrTeacher(Teacher[AdrConfig]):
    """Automatic domain randomization on the unit box; decides at every episode."""

    decides = "episode"

    warmup_what = "the starting point until a bound's queue is full (queue_len)"

    @classmethod
    def warmup_episodes(cls, config: AdrConfig, dims: int) -> int:
        return config.queue_len  # the box is a point: every episode counts at every bound

    def __post_init__(self) -> None:
        super().__post_init__()
        cfg, space = self.config, self.family.space
        unknown = sorted(set(cfg.initial) - set(space.names))
        if unknown:
            raise TeacherError(
                f"adr initial: unknown parameter(s) {', '.join(unknown)} "
                f"(known: {', '.join(space.names)})"
            )
        easiest = space.from_difficulty(np.zeros(len(space.specs))).model_dump()
        try:
            start_params = self.family.params({**easiest, **cfg.initial})
        except ValidationError as exc:
            raise TeacherError(f"adr initial: {exc}") from exc
        start = np.clip(space.to_unit(start_params), 0.0, 1.0)
        self.high = self.family.solved_return if cfg.high_return is None else cfg.high_return
        self.low = self.family.low_return if cfg.low_return is None else cfg.low_return
        if self.low >= self.high:
            raise TeacherError(
                f"adr: low_return ({self.low:g}) must be below high_return ({self.high:g})"
            )
        self._lo, self._hi = start.copy(), start.copy()  # the box, in unit coordinates
        dim = len(start)
        self._queues: list[list[list[float]]] = [[[], []] for _ in range(dim)]  # [low, high]
        self._moves = 0

    def initial(self) -> EnvParams:
        return self._draw()

    def next(self, feedback: Feedback) -> EnvParams:
        self.observe(feedback.params, feedback.require_return("adr"))
        return self._draw()

    def observe(self, params: EnvParams, episode_return: float) -> None:
        """Queue the return at every bound the task sits on; move the bounds whose queue
        is full."""
        task = self.family.space.to_unit(params)
        step, n = self.config.step, self.config.queue_len
        for i in range(len(task)):
            lo, hi = self._lo[i], self._hi[i]  # both tests read the box before this episode
            for side, bound in ((0, lo), (1, hi)):
                if abs(task[i] - bound) > AT_BOUND:
                    continue
                queue = self._queues[i][side]
                queue.append(float(episode_return))
                if len(queue) < n:
                    continue
                mean = float(np.mean(queue))
                self._queues[i][side] = []
                if mean >= self.high:
                    grow = -step if side == 0 else step
                elif mean <= self.low:
                    grow = step if side == 0 else -step
                else:
                    continue
                if side == 0:
                    self._lo[i] = float(np.clip(lo + grow, 0.0, self._hi[i]))
                else:
                    self._hi[i] = float(np.clip(hi + grow, self._lo[i], 1.0))
                moved = self._lo[i] if side == 0 else self._hi[i]
                self._moves += int(moved != bound)

    def _draw(self) -> EnvParams:
        task = self.rng.uniform(self._lo, self._hi)
        if self.rng.random() < self.config.boundary_p:
            i = int(self.rng.integers(len(task)))
            if self._lo[i] > 0.0 or self._hi[i] < 1.0:  # not both bounds at the edge
                task[i] = self._lo[i] if self.rng.random() < 0.5 else self._hi[i]
        return self.family.space.from_unit(task)  # type: ignore[return-value]

    @property
    def box(self) -> tuple[np.ndarray, np.ndarray]:
        """The current box in unit coordinates (low, high)."""
        return self._lo.copy(), self._hi.copy()

    def summary(self) -> dict[str, Any]:
        space = self.family.space
        low = space.to_array(space.from_unit(self._lo))
        high = space.to_array(space.from_unit(self._hi))
        box = {n: [float(a), float(b)] for n, a, b in zip(space.names, low, high, strict=True)}
        return {"bound_moves": self._moves, "box": box}

    def state_dict(self) -> dict[str, Any]:
        return {
            **super().state_dict(),
            "low": self._lo.tolist(),
            "high": self._hi.tolist(),
            "queues": self._queues,
            "moves": self._moves,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        super().load_state_dict(state)
        self._lo = np.asarray(state["low"], dtype=np.float64)
        self._hi = np.asarray(state["high"], dtype=np.float64)
        self._queues = [[list(map(float, q)) for q in sides] for sides in state["queues"]]
        self._moves = int(state["moves"])
