"""GoalGAN: a small GAN proposing goals of intermediate difficulty (Florensa et al. 2018).

Written from the paper's description; TeachMyAgent's GoalGAN was read for its defaults.
A goal is a point of the unit cube of the parameters. The generator maps noise to goals
(plus Gaussian noise of ``noise_level``); each generated goal is played ``rollouts``
times, and its mean return, scaled to [0, 1] (`returns.ReturnScale`), labels it a goal
of intermediate difficulty (GOID) when it lies within ``[goid_low, goid_high]``. Goals
scoring above ``goid_high`` join a buffer of mastered goals (only when farther than
``mastered_distance`` times the cube's diagonal from every goal already there, the
reference's filter), from which a ``p_old`` share of the proposals is replayed (with the
same noise). Every ``update_size`` labelled goals, the GAN trains for ``gan_iterations``
steps (250, the reference's) as a least-squares GAN with labels: each step, the
discriminator sees a minibatch of ``batch`` labelled goals (taken in turn from the
labelled set, as the reference's feed cycles through it) and as many generated ones,
pushing GOIDs toward 1 and the other goals and generated ones toward -1; the generator
pushes its goals toward 0. Both networks learn with RMSProp (TensorFlow 1's, as the
reference: decay 0.9, mean square started at 1, ``lr`` 1e-3), or Adam with
``optimizer="adam"``. While every return seen is the same, the scaled returns are all 0
(`returns.ReturnScale`): no goal is intermediate, none mastered, and the GAN does not
train. Before any training the generator is fitted to uniform goals over the cube
(``pretrain``, with Adam: RMSProp's mean square, started at 1, takes far more steps), so
the first proposals cover the space.

Our choices, not the paper's: the networks are smaller (``hidden`` units, two layers),
and every weight and noise draw comes from the teacher's numpy generator, so a seed
fixes the proposals and `state_dict` holds the whole GAN (weights and optimiser
moments). torch is imported by this module only, when the teacher is built.
"""

from __future__ import annotations

import itertools
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
from pydantic import Field, model_validator

from acl_llm.envs import EnvParams

from .base import Feedback, Teacher
from .returns import ReturnScale, ScaledReturns

if TYPE_CHECKING:
    import torch


class GoalGanConfig(ScaledReturns):
    goid_low: float = Field(0.25, ge=0, le=1, description="least scaled return of a GOID")
    goid_high: float = Field(0.75, ge=0, le=1, description="largest scaled return of a GOID")
    rollouts: int = Field(2, ge=1, description="episodes per generated goal before labelling")
    update_size: int = Field(100, ge=1, description="labelled goals between two trainings")
    gan_iterations: int = Field(250, ge=1, description="GAN steps per training")
    batch: int = Field(64, ge=1, le=65_536, description="labelled and generated goals per GAN step")
    noise_level: float = Field(0.01, ge=0, description="std of the noise added to goals")
    p_old: float = Field(0.2, ge=0, le=1, description="share of goals replayed from the mastered")
    hidden: int = Field(64, ge=4, le=4096, description="units of each hidden layer")
    lr: float = Field(1e-3, gt=0, description="learning rate of both networks")
    optimizer: Literal["rmsprop", "adam"] = Field("rmsprop", description="of both networks")
    mastered_distance: float = Field(
        0.01, ge=0, description="least distance of a new mastered goal to the others (diagonals)"
    )
    pretrain: bool = Field(True, description="fit the generator to uniform goals first")

    @model_validator(mode="after")
    def _band(self) -> GoalGanConfig:
        if self.goid_low > self.goid_high:
            raise ValueError(f"goid_low ({self.goid_low}) must not exceed goid_high")
        return self


def _mlp(sizes: list[int], rng: np.random.Generator) -> torch.nn.Sequential:
    """A ReLU MLP whose weights are drawn from ``rng`` (PyTorch's default Linear bounds)."""
    import torch

    layers: list[torch.nn.Module] = []
    for i, (n_in, n_out) in enumerate(itertools.pairwise(sizes)):
        linear = torch.nn.Linear(n_in, n_out)
        bound = 1.0 / np.sqrt(n_in)
        with torch.no_grad():
            linear.weight.copy_(torch.from_numpy(rng.uniform(-bound, bound, (n_out, n_in))))
            linear.bias.copy_(torch.from_numpy(rng.uniform(-bound, bound, n_out)))
        layers.append(linear)
        if i < len(sizes) - 2:
            layers.append(torch.nn.ReLU())
    return torch.nn.Sequential(*layers)


class GoalGanTeacher(Teacher[GoalGanConfig]):
    """Goals from a GAN trained on goals of intermediate difficulty; per episode."""

    decides = "episode"

    warmup_what = (
        "near-uniform goals of the pretrained generator until the first GAN training "
        "(update_size x rollouts)"
    )

    @classmethod
    def warmup_episodes(cls, config: GoalGanConfig, dims: int) -> int:
        return config.update_size * config.rollouts  # labelled goals: rollouts episodes each

    def __post_init__(self) -> None:
        super().__post_init__()
        cfg, dim = self.config, len(self.family.space.specs)
        self._dim = dim
        self._gen = _mlp([dim, cfg.hidden, cfg.hidden, dim], self.rng)
        self._dis = _mlp([dim, cfg.hidden, cfg.hidden, 1], self.rng)
        optimiser = _Adam if cfg.optimizer == "adam" else _RMSProp
        self._gen_opt = optimiser(list(self._gen.parameters()), cfg.lr)
        self._dis_opt = optimiser(list(self._dis.parameters()), cfg.lr)
        self._scale = ReturnScale(cfg.return_range)
        self._queue: list[list[float]] = []  # generated goals still to play
        self._goal: np.ndarray = np.zeros(dim)  # the goal proposed last
        self._generated = False  # ... and whether the GAN made it (not a replay)
        self._pending: list[float] = []  # returns of the current generated goal so far
        self._goals: list[list[float]] = []  # labelled goals since the last training
        self._labels: list[bool] = []
        self._mastered: list[list[float]] = []
        self._trainings = 0
        if cfg.pretrain:
            self._pretrain()

    # -- the GAN -----------------------------------------------------------------------
    def _tensor(self, x: np.ndarray) -> torch.Tensor:
        import torch

        return torch.from_numpy(np.asarray(x, dtype=np.float32))

    def _generate(self, n: int) -> torch.Tensor:
        """``n`` generator goals in the unit cube (a sigmoid output), with gradients."""
        import torch

        z = self._tensor(self.rng.standard_normal((n, self._dim)))
        return torch.sigmoid(self._gen(z))

    def _pretrain(self) -> None:
        """Fit the generator to uniform goals: by regression onto the normal CDF of its
        noise (Phi(z) is uniform on the cube), which converges where a GAN on uniform
        samples takes many steps."""
        import torch

        cfg = self.config
        adam = _Adam(list(self._gen.parameters()), cfg.lr)  # ours, as the pretraining is
        for _ in range(cfg.gan_iterations):
            z = self._tensor(self.rng.standard_normal((cfg.batch, self._dim)))
            target = 0.5 * (1.0 + torch.erf(z / np.sqrt(2.0)))
            adam.step(((torch.sigmoid(self._gen(z)) - target) ** 2).mean())

    def _train(self, goals: np.ndarray, labels: np.ndarray) -> None:
        cfg = self.config
        x, y = self._tensor(goals), self._tensor(labels.astype(np.float64))[:, None]
        n = len(goals)
        for i in range(cfg.gan_iterations):
            rows = np.arange(n) if n <= cfg.batch else (i * cfg.batch + np.arange(cfg.batch)) % n
            xb, yb = x[rows], y[rows]
            fake = self._generate(cfg.batch)
            d_real, d_fake = self._dis(xb), self._dis(fake.detach())
            d_loss = (yb * (d_real - 1) ** 2 + (1 - yb) * (d_real + 1) ** 2).mean() + (
                (d_fake + 1) ** 2
            ).mean()
            self._dis_opt.step(d_loss)
            self._gen_opt.step((self._dis(self._generate(cfg.batch)) ** 2).mean())

    # -- proposals ---------------------------------------------------------------------
    def initial(self) -> EnvParams:
        return self._propose()

    def next(self, feedback: Feedback) -> EnvParams:
        self.observe(feedback.require_return("goal-gan"))
        return self._propose()

    def observe(self, episode_return: float) -> None:
        """Record the return of the goal proposed last; label it after its rollouts."""
        cfg = self.config
        self._scale.see(episode_return)
        if not self._generated:
            return
        self._pending.append(float(episode_return))
        if len(self._pending) < cfg.rollouts:
            return
        score = float(self._scale(np.mean(self._pending)))
        self._pending = []
        self._goals.append(self._goal.tolist())
        self._labels.append(cfg.goid_low <= score <= cfg.goid_high)
        if score > cfg.goid_high and self._far_from_mastered(self._goal):
            self._mastered.append(self._goal.tolist())
        if len(self._goals) >= cfg.update_size:
            if any(self._labels):
                self._train(np.array(self._goals), np.array(self._labels))
                self._trainings += 1
            self._goals, self._labels = [], []

    def _far_from_mastered(self, goal: np.ndarray) -> bool:
        """True when ``goal`` lies farther than ``mastered_distance`` diagonals of the cube
        from every mastered goal (always, with none yet or a distance of 0)."""
        limit = self.config.mastered_distance * np.sqrt(self._dim)
        if not self._mastered or limit <= 0:
            return True
        gaps = np.linalg.norm(np.asarray(self._mastered) - goal, axis=1)
        return bool(gaps.min() > limit)

    def _propose(self) -> EnvParams:
        cfg = self.config
        if self._queue:
            self._goal = np.array(self._queue.pop(0))
        elif self._mastered and self.rng.random() < cfg.p_old:
            old = np.array(self._mastered[int(self.rng.integers(len(self._mastered)))])
            self._goal = np.clip(old + cfg.noise_level * self.rng.standard_normal(self._dim), 0, 1)
            self._generated = False
        else:
            import torch

            with torch.no_grad():
                goal = self._generate(1)[0].numpy().astype(np.float64)
            goal += cfg.noise_level * self.rng.standard_normal(self._dim)
            self._goal = np.clip(goal, 0.0, 1.0)
            self._queue = [self._goal.tolist()] * (cfg.rollouts - 1)
            self._generated = True
        return self.family.space.from_unit(self._goal)  # type: ignore[return-value]

    # -- reporting and state -----------------------------------------------------------
    def summary(self) -> dict[str, Any]:
        return {"gan_trainings": self._trainings, "mastered_goals": len(self._mastered)}

    def state_dict(self) -> dict[str, Any]:
        return {
            **super().state_dict(),
            "generator": _plain(self._gen.state_dict()),
            "discriminator": _plain(self._dis.state_dict()),
            "generator_optimizer": self._gen_opt.state_dict(),
            "discriminator_optimizer": self._dis_opt.state_dict(),
            "scale": self._scale.state_dict(),
            "queue": [list(g) for g in self._queue],
            "goal": self._goal.tolist(),
            "generated": self._generated,
            "pending": list(self._pending),
            "goals": [list(g) for g in self._goals],
            "labels": list(self._labels),
            "mastered": [list(g) for g in self._mastered],
            "trainings": self._trainings,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        super().load_state_dict(state)
        self._gen.load_state_dict(_tensors(state["generator"]))
        self._dis.load_state_dict(_tensors(state["discriminator"]))
        self._gen_opt.load_state_dict(state["generator_optimizer"])
        self._dis_opt.load_state_dict(state["discriminator_optimizer"])
        self._scale.load_state_dict(state["scale"])
        self._queue = [list(g) for g in state["queue"]]
        self._goal = np.asarray(state["goal"], dtype=np.float64)
        self._generated = bool(state["generated"])
        self._pending = [float(r) for r in state["pending"]]
        self._goals = [list(g) for g in state["goals"]]
        self._labels = [bool(b) for b in state["labels"]]
        self._mastered = [list(g) for g in state["mastered"]]
        self._trainings = int(state["trainings"])


def _plain(state: dict[str, torch.Tensor]) -> dict[str, dict[str, Any]]:
    """A module's state dict as JSON-ready lists (float32 values round-trip exactly)."""
    return {
        k: {"tensor": v.tolist(), "dtype": str(v.dtype).removeprefix("torch.")}
        for k, v in state.items()
    }


def _tensors(state: dict[str, dict[str, Any]]) -> dict[str, torch.Tensor]:
    """The inverse of `_plain`."""
    import torch

    return {
        k: torch.tensor(v["tensor"], dtype=getattr(torch, v["dtype"])) for k, v in state.items()
    }


class _Adam:
    """Adam (Kingma and Ba 2015) on a list of tensors, with its moments as plain state.

    torch.optim's Adam would do, but its first use imports torch's compiler stack (about
    9 s here), a cost a teacher need not pay.
    """

    betas = (0.9, 0.999)
    eps = 1e-8

    def __init__(self, params: list[torch.Tensor], lr: float) -> None:
        import torch

        self.params, self.lr, self.t = params, lr, 0
        self.m = [torch.zeros_like(p) for p in params]
        self.v = [torch.zeros_like(p) for p in params]

    def step(self, loss: torch.Tensor) -> None:
        """One Adam step down the gradient of ``loss`` (other parameters' grads untouched)."""
        import torch

        grads = torch.autograd.grad(loss, self.params)
        self.t += 1
        b1, b2 = self.betas
        with torch.no_grad():
            for p, g, m, v in zip(self.params, grads, self.m, self.v, strict=True):
                m.mul_(b1).add_(g, alpha=1 - b1)
                v.mul_(b2).addcmul_(g, g, value=1 - b2)
                m_hat = m / (1 - b1**self.t)
                v_hat = v / (1 - b2**self.t)
                p.sub_(self.lr * m_hat / (v_hat.sqrt() + self.eps))

    def state_dict(self) -> dict[str, Any]:
        return {
            "t": self.t,
            "m": [m.tolist() for m in self.m],
            "v": [v.tolist() for v in self.v],
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        import torch

        self.t = int(state["t"])
        self.m = [torch.tensor(m, dtype=torch.float32) for m in state["m"]]
        self.v = [torch.tensor(v, dtype=torch.float32) for v in state["v"]]


class _RMSProp(_Adam):
    """RMSProp as TensorFlow 1's ``RMSPropOptimizer`` (the reference's): a mean square of
    the gradients that starts at 1 and decays by 0.9, no momentum, epsilon 1e-10.

    Its moments are kept in `_Adam`'s fields (``v`` the mean square; ``m`` unused), so
    the state is the same shape.
    """

    decay = 0.9
    eps = 1e-10

    def __init__(self, params: list[torch.Tensor], lr: float) -> None:
        import torch

        super().__init__(params, lr)
        self.v = [torch.ones_like(p) for p in params]

    def step(self, loss: torch.Tensor) -> None:
        """One RMSProp step down the gradient of ``loss``."""
        import torch

        grads = torch.autograd.grad(loss, self.params)
        self.t += 1
        with torch.no_grad():
            for p, g, v in zip(self.params, grads, self.v, strict=True):
                v.mul_(self.decay).addcmul_(g, g, value=1 - self.decay)
                p.sub_(self.lr * g / (v + self.eps).sqrt())
