"""ACCEL (Parker-Holder et al., ICML 2022): prioritized level replay whose replayed
levels are edited, on the unit cube.

Written from the paper and the ACCEL loop of JaxUED (its ``on_replay_levels`` then
``on_mutate_levels``). It is `plr` with one more kind of episode: the episode after a
replay plays an *edit* of the level just replayed, a small move in parameter space
(``mutation``: ``"gaussian"`` adds noise of std ``mutation_size`` to every coordinate;
``"step"`` moves every coordinate by ``mutation_size`` up or down at random), clipped to
the cube. The edited level is then scored as plr scores a new level (the learner's
``Feedback.episode_score``) and offered to plr's buffer the same way: it enters while the
buffer has room, and afterwards replaces the lowest-scoring level when it scores higher.
Replays, new levels, the replay distribution and the buffer are plr's (`PlrTeacher`),
options included; the learner trains on edited levels too (JaxUED's
``exploratory_grad_updates``), since a teacher here only chooses levels.

Warm-up: plr's. Edits start with the first replay, and every replay is followed by one
edit, so the share of edited episodes follows plr's replay schedule.
"""

from __future__ import annotations

import math
from typing import Any, Literal

import numpy as np
from pydantic import Field

from acl_llm.envs import EnvParams

from .plr import PlrConfig, PlrTeacher


class AccelConfig(PlrConfig):
    mutation: Literal["gaussian", "step"] = Field(
        "gaussian", description="edit: Gaussian noise, or a fixed step up or down per coordinate"
    )
    mutation_size: float = Field(
        0.05, gt=0, le=1, description="edit size in unit coordinates (std, or step length)"
    )


class AccelTeacher(PlrTeacher):
    """ACCEL: plr whose replayed levels are edited by small moves in parameter space, each
    edit played next and offered to the buffer (warm-up: plr's, no edit before a replay)."""

    Config = AccelConfig
    config: AccelConfig

    @classmethod
    def warmup_episodes(cls, config: Any, dims: int) -> int:
        """plr's warm-up, within which nothing is replayed and so nothing edited: new
        levels until ``rho`` of the buffer is filled (1 episode when plr has no ``rho``
        and replays from its second episode).

        Args:
            config: the teacher's `AccelConfig`.
            dims: the number of parameters (unused).

        Returns:
            The warm-up's length in episodes.
        """
        return max(1, math.ceil(getattr(config, "rho", 0.0) * config.buffer_size))

    def __post_init__(self) -> None:
        super().__post_init__()
        self._edits = 0

    def mutate(self, level: np.ndarray) -> np.ndarray:
        """An edit of ``level`` (unit coordinates): a small move, clipped to the cube.

        Args:
            level: the parent level, a point of the unit cube.

        Returns:
            The child level.
        """
        cfg = self.config
        if cfg.mutation == "gaussian":
            move = self.rng.normal(0.0, cfg.mutation_size, size=level.shape)
        else:
            move = cfg.mutation_size * self.rng.choice([-1.0, 1.0], size=level.shape)
        return np.clip(level + move, 0.0, 1.0)

    def _draw(self) -> EnvParams:
        """After a replay, an edit of the replayed level (offered as a new level); else plr's."""
        if self._replayed is None:
            return super()._draw()
        self._draws += 1
        self._replayed = None  # scored as a new level by `observe`
        self._playing = self.mutate(self._playing)
        self._edits += 1
        return self.family.space.from_unit(self._playing)  # type: ignore[return-value]

    def summary(self) -> dict[str, Any]:
        return {**super().summary(), "edits": self._edits}

    def state_dict(self) -> dict[str, Any]:
        return {**super().state_dict(), "edits": self._edits}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        super().load_state_dict(state)
        self._edits = int(state["edits"])
