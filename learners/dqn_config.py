"""`DQNConfig`, the Double DQN hyperparameters, apart from the learners that use them:
a run's configuration (and the ``runner`` command's flags) reads it without importing
torch."""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import ConfigDict, Field

from acl_llm.envs.settings import Settings

#: One hidden layer's width: bounded, so that a typo fails here, not as an allocation.
Width = Annotated[int, Field(ge=1, le=4096)]
#: The largest replay buffer and batch a learner is given (memory is allocated up front).
MAX_BUFFER = 10_000_000
MAX_BATCH = 65_536


class DQNConfig(Settings):
    """Hyperparameters of `DoubleDQN`; defaults follow the paper where it gives them."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    hidden: tuple[Width, ...] = Field((16, 16), description="hidden layer widths")
    batch_size: int = Field(64, ge=1, le=MAX_BATCH)
    lr: float = Field(1e-3, gt=0, description="Adam learning rate (alpha)")
    gamma: float = Field(0.99, ge=0, le=1)
    buffer_size: int = Field(100_000, ge=1, le=MAX_BUFFER)
    learning_starts: int = Field(1_000, ge=0, description="steps before the first update")
    target_update_every: int = Field(1_000, ge=1, description="C: target copy period")
    eps_start: float = Field(1.0, ge=0, le=1)
    eps_min: float = Field(0.05, ge=0, le=1)
    eps_decay: float = Field(0.9999, gt=0, le=1, description="epsilon *= eps_decay each step")
    eval_every: int = Field(5_000, ge=1, description="T_eval: steps between evaluations")
    loss: Literal["mse", "huber"] = "mse"
    max_grad_norm: float | None = Field(10.0, gt=0)
    seed: int = 0
