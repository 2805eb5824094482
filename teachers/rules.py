"""A rule-based teacher that applies the paper's rules to the evaluation returns.

* The return is high (>= ``high_return``) or has converged at a decent level: harder.
* The return is not rising and stays low: easier.
* Otherwise (still learning): keep.

Difficulty moves along each parameter's "harder" direction by a share of its range,
so every proposal stays within the bounds of the family's parameter space. The return
thresholds default to the family's (`EnvFamily.solved_return` and `EnvFamily.low_return`:
200 and 0 for LunarLander).
"""

from __future__ import annotations

import numpy as np
from pydantic import Field

from acl_llm.envs import EnvParams

from .base import Feedback, Teacher, TeacherConfig


class RuleConfig(TeacherConfig):
    start_level: float = Field(0.2, ge=0, le=1, description="initial difficulty of every parameter")
    harder_step: float = Field(0.15, gt=0, le=1, description="share of the range to go harder")
    easier_step: float = Field(0.1, gt=0, le=1, description="share of the range to go easier")
    high_return: float | None = Field(
        None, description="return that counts as mastered (default: the family's solved return)"
    )
    low_return: float | None = Field(
        None, description="a flat return below this is 'not learning' (default: the family's)"
    )
    window: int = Field(3, ge=2, description="evaluation rows that define 'recent'")
    converge_tol: float = Field(10.0, ge=0, description="recent std and rise below this: converged")


class RuleTeacher(Teacher[RuleConfig]):
    """The paper's rules, written as code."""

    def __post_init__(self) -> None:
        super().__post_init__()
        #: The settings, with the family's thresholds where none were given.
        self.rules = with_family_thresholds(
            self.config, self.family.solved_return, self.family.low_return
        )

    def initial(self) -> EnvParams:
        level = np.full(len(self.family.space.specs), self.rules.start_level)
        return self.family.space.from_difficulty(level)  # type: ignore[return-value]

    def next(self, feedback: Feedback) -> EnvParams:
        verdict = self.judge([r["eval_return_mean"] for r in feedback.current_rows()])
        if verdict == "keep":
            return feedback.params
        space = self.family.space
        level = step_level(space.difficulty(feedback.params), verdict, self.rules)
        return space.from_difficulty(level)  # type: ignore[return-value]

    def judge(self, returns: list[float]) -> str:
        """``"harder"``, ``"easier"`` or ``"keep"`` for a series of evaluation returns."""
        return judge_returns(returns, self.rules)


def with_family_thresholds(cfg: RuleConfig, high: float, low: float) -> RuleConfig:
    """``cfg`` with ``high``/``low`` for the return thresholds it leaves unset."""
    return cfg.model_copy(
        update={
            "high_return": high if cfg.high_return is None else cfg.high_return,
            "low_return": low if cfg.low_return is None else cfg.low_return,
        }
    )


def step_level(level: np.ndarray, verdict: str, cfg: RuleConfig) -> np.ndarray:
    """Difficulty ``level`` moved as ``verdict`` says: up by ``harder_step`` for
    ``"harder"``, down by ``easier_step`` for ``"easier"``, unchanged for ``"keep"``."""
    if verdict == "harder":
        return level + cfg.harder_step
    if verdict == "easier":
        return level - cfg.easier_step
    return level


def judge_returns(returns: list[float], cfg: RuleConfig) -> str:
    """The rules on a series of evaluation returns: ``"harder"``, ``"easier"`` or ``"keep"``.

    ``cfg`` must hold both thresholds (see `with_family_thresholds`)."""
    if cfg.high_return is None or cfg.low_return is None:
        raise ValueError("judge_returns needs high_return and low_return set")
    finite = [r for r in returns if np.isfinite(r)]
    if len(finite) < cfg.window:
        return "keep"
    recent = np.array(finite[-cfg.window :])
    if recent.mean() >= cfg.high_return:
        return "harder"
    earlier = np.array(finite[: -cfg.window]) if len(finite) > cfg.window else recent[:1]
    rise = recent.mean() - earlier.mean()
    flat = rise < cfg.converge_tol and recent.std() < max(cfg.converge_tol, 1e-9) * 3
    if flat and recent.mean() >= cfg.low_return:
        return "harder"
    if rise <= 0 and recent.mean() < cfg.low_return:
        return "easier"
    return "keep"
