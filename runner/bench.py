"""``runner bench``: training and evaluation speed, side by side on this machine.

Every figure comes from one run of `run_bench`, measured one after another on the same
machine, with the same network (hidden 16x16), batch 64 and one gradient step per
environment step. Training rates are measured after a warm-up of ``learning_starts``
steps, so every measured step includes an update. Rows:

* raw env: LunarLander steps with random actions, no learning (the physical limit);
* plain PyTorch: `DoubleDQN` (learners/dqn.py), autograd and torch.optim.Adam;
* SB3: Stable-Baselines3 DQN, ``train_freq=1, gradient_steps=1`` (if installed);
* fast-dqn: `FastDQN`, one run;
* fast-dqn K batched: K runs in lock-step, split over worker processes (one per
  core by default), next to the raw env rate of as many processes at once;
* evaluation: the lock-step evaluator `run_episodes` (and `run_episodes_parallel`,
  lock-step in each of the worker processes, as the test set is evaluated) against
  `run_episodes_sequential` (one episode at a time), with the same greedy policy, and
  the sequential loop with that policy run as a torch module (as a plain
  implementation evaluates).
"""

from __future__ import annotations

import logging
import multiprocessing
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
import torch
from pydantic import BaseModel, ConfigDict, Field

from acl_llm.envs import get_family
from acl_llm.learners import DoubleDQN, DQNConfig, FastDQN, TrainJob
from acl_llm.learners.evaluate import run_episodes, run_episodes_parallel, run_episodes_sequential

log = logging.getLogger(__name__)


class BenchConfig(BaseModel):
    """Sizes of one benchmark run; `QUICK` takes about a minute."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    steps: int = Field(20_000, ge=1, description="measured steps of each single-run row")
    runs: int = Field(32, ge=1, description="K: runs trained together in the batched row")
    batched_steps: int = Field(5_000, ge=1, description="measured steps of each batched run")
    workers: int = Field(2, ge=1, description="processes of the batched rows")
    learning_starts: int = Field(1_000, ge=64, description="warm-up steps before measuring")
    eval_envs: int = Field(10, ge=1)
    eval_episodes: int = Field(100, ge=1)
    sb3: bool = Field(True, description="include Stable-Baselines3 when it is installed")
    seed: int = 0


QUICK = {"steps": 3_000, "runs": 16, "batched_steps": 1_500, "eval_episodes": 10}


@dataclass
class Row:
    """One line of the table: a rate in steps per second, and what it was measured on."""

    name: str
    rate: float
    steps: int
    seconds: float
    processes: int = 1
    note: str = ""
    ratios: dict[str, float] = field(default_factory=dict)


def _params() -> Any:
    family = get_family("lunar-lander")
    return family, family.params(family.default_params)


def _dqn_config(cfg: BenchConfig) -> DQNConfig:
    return DQNConfig(learning_starts=cfg.learning_starts, seed=cfg.seed)


def _timed(fn: Callable[[], None]) -> float:
    start = time.perf_counter()
    fn()
    return time.perf_counter() - start


def env_rate(steps: int, seed: int) -> tuple[int, float]:
    """Raw env steps with random actions: (steps, seconds)."""
    family, params = _params()
    env = family.make(params, seed)
    rng = np.random.default_rng(seed)

    def loop() -> None:
        for _ in range(steps):
            _, _, term, trunc, _ = env.step(int(rng.integers(4)))
            if term or trunc:
                env.reset()

    return steps, _timed(loop)


def plain_rate(cfg: BenchConfig) -> tuple[int, float]:
    family, params = _params()
    env = family.make(params, cfg.seed)
    learner = DoubleDQN.for_env(env, _dqn_config(cfg))
    learner.train(env, cfg.learning_starts)
    return cfg.steps, _timed(lambda: learner.train(env, cfg.steps))


def fast_rate(cfg: BenchConfig) -> tuple[int, float]:
    family, params = _params()
    env = family.make(params, cfg.seed)
    learner = FastDQN.for_env(env, _dqn_config(cfg))
    learner.train(env, cfg.learning_starts)
    return cfg.steps, _timed(lambda: learner.train(env, cfg.steps))


def sb3_rate(cfg: BenchConfig) -> tuple[int, float] | None:
    """Stable-Baselines3 DQN at one update per step, or None when it is not installed."""
    try:
        from stable_baselines3 import DQN
    except ImportError:
        return None
    family, params = _params()
    env = family.make(params, cfg.seed)
    d = _dqn_config(cfg)
    model = DQN("MlpPolicy", env, learning_rate=d.lr, buffer_size=d.buffer_size,
                learning_starts=d.learning_starts, batch_size=d.batch_size, gamma=d.gamma,
                train_freq=1, gradient_steps=1, target_update_interval=d.target_update_every,
                policy_kwargs={"net_arch": list(d.hidden)}, device="cpu", seed=cfg.seed)
    model.learn(total_timesteps=cfg.learning_starts)
    return cfg.steps, _timed(lambda: model.learn(total_timesteps=cfg.steps,
                                                 reset_num_timesteps=False))


# -- several processes at once ---------------------------------------------------------
def _worker(kind: str, runs: int, steps: int, cfg: dict[str, Any], seed: int,
            barrier: Any, results: Any) -> None:
    """Set up, wait for every worker, then measure ``runs`` x ``steps`` steps."""
    torch.set_num_threads(1)
    bench = BenchConfig.model_validate(cfg)
    family, params = _params()
    if kind == "env":
        barrier.wait()
        start = time.monotonic()
        env_rate(steps, seed)
        results.put((steps, start, time.monotonic()))
        return
    d = _dqn_config(bench)
    envs = [family.make(params, seed + i) for i in range(runs)]
    learners = FastDQN.for_envs(envs[0], [d.model_copy(update={"seed": seed + i})
                                          for i in range(runs)])
    FastDQN.train_together([TrainJob(ln, e, bench.learning_starts)
                            for ln, e in zip(learners, envs, strict=True)])
    barrier.wait()
    start = time.monotonic()
    FastDQN.train_together([TrainJob(ln, e, steps) for ln, e in zip(learners, envs, strict=True)])
    results.put((runs * steps, start, time.monotonic()))


def parallel_rate(kind: str, cfg: BenchConfig, runs: int, steps: int) -> tuple[int, float]:
    """Aggregate (steps, seconds) of ``cfg.workers`` processes started together."""
    ctx = multiprocessing.get_context("spawn")
    workers = min(cfg.workers, runs)
    barrier, results = ctx.Barrier(workers), ctx.Queue()
    shares = [len(s) for s in np.array_split(np.arange(runs), workers)]
    procs = [ctx.Process(target=_worker, args=(kind, share, steps, cfg.model_dump(),
                                                cfg.seed + 1000 * w, barrier, results))
             for w, share in enumerate(shares)]
    for p in procs:
        p.start()
    done = [results.get() for _ in procs]
    for p in procs:
        p.join()
        if p.exitcode != 0:
            raise RuntimeError(f"benchmark worker exited with code {p.exitcode}")
    total = sum(d[0] for d in done)
    return total, max(d[2] for d in done) - min(d[1] for d in done)


# -- evaluation ----------------------------------------------------------------------
def eval_rates(cfg: BenchConfig) -> list[Row]:
    """The lock-step evaluator against one episode at a time, on the same episodes."""
    family, params = _params()
    probe = family.make(params, 0)
    learner = FastDQN.for_env(probe, _dqn_config(cfg))  # untrained: short episodes
    net = learner.network()

    def torch_policy(obs: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            return net(torch.as_tensor(obs, dtype=torch.float32)).argmax(dim=1).numpy()

    def envs() -> list[Any]:
        return [family.make(params, cfg.seed + 10 + i) for i in range(cfg.eval_envs)]

    def parallel(policy: Callable, e: list[Any], episodes: int) -> Any:
        return run_episodes_parallel(policy, e, episodes, cfg.workers)

    rows = []
    for name, runner, policy in (
        ("eval: one episode at a time, torch policy", run_episodes_sequential, torch_policy),
        ("eval: one episode at a time", run_episodes_sequential, learner.act),
        ("eval: lock-step (project)", run_episodes, learner.act),
        (f"eval: lock-step, {cfg.workers} processes (project)", parallel, learner.act),
    ):
        e = envs()
        start = time.perf_counter()
        _, lengths = runner(policy, e, cfg.eval_episodes)
        seconds = time.perf_counter() - start
        steps = int(lengths.sum())
        rows.append(Row(name, steps / seconds, steps, seconds,
                        note=f"{cfg.eval_envs} envs x {cfg.eval_episodes} episodes"))
    return rows


def _row(name: str, measured: tuple[int, float], processes: int = 1, note: str = "") -> Row:
    steps, seconds = measured
    return Row(name, steps / seconds, steps, seconds, processes, note)


def run_bench(cfg: BenchConfig, progress: Callable[[str], None] | None = None) -> list[Row]:
    """Measure every row (see the module docstring) and fill in the ratios."""
    say = progress or (lambda _msg: None)
    torch.set_num_threads(1)
    rows: list[Row] = []
    say("raw env")
    rows.append(_row("raw env (random actions)", env_rate(cfg.steps, cfg.seed)))
    say("plain PyTorch Double DQN")
    rows.append(_row("plain PyTorch DDQN (learners/dqn.py)", plain_rate(cfg)))
    sb3 = sb3_rate(cfg) if cfg.sb3 else None
    if sb3 is not None:
        say("Stable-Baselines3 DQN")
        rows.append(_row("SB3 DQN train_freq=1 gradient_steps=1", sb3))
    say("fast-dqn, one run")
    rows.append(_row("fast-dqn, 1 run", fast_rate(cfg)))
    workers = min(cfg.workers, cfg.runs)
    say(f"raw env, {workers} processes")
    env_par = _row(f"raw env, {workers} processes", parallel_rate("env", cfg, workers, cfg.steps),
                   workers)
    rows.append(env_par)
    say(f"fast-dqn, {cfg.runs} runs batched")
    rows.append(_row(f"fast-dqn, {cfg.runs} runs batched", parallel_rate(
        "fast", cfg, cfg.runs, cfg.batched_steps), workers,
        f"{workers} processes x {cfg.runs // workers} runs, aggregate"))
    say("evaluation")
    evals = eval_rates(cfg)
    by_name = {r.name: r for r in rows}
    plain = by_name["plain PyTorch DDQN (learners/dqn.py)"].rate
    sb3_row = next((r for r in rows if r.name.startswith("SB3")), None)
    for r in rows:
        if sb3_row is not None:
            r.ratios["x SB3"] = r.rate / sb3_row.rate
        r.ratios["x plain"] = r.rate / plain
        raw = env_par.rate if r.processes > 1 else rows[0].rate
        r.ratios["of raw env"] = r.rate / raw
    for r in evals:
        r.ratios["x sequential"] = r.rate / evals[1].rate
        r.ratios["x sequential torch"] = r.rate / evals[0].rate
    return rows + evals


def format_table(rows: list[Row]) -> str:
    """A Markdown table of the rows."""
    lines = ["| what | steps/s | x SB3 | x plain PyTorch | of raw env (same cores) | notes |",
             "|---|---:|---:|---:|---:|---|"]
    evals = [r for r in rows if r.name.startswith("eval")]
    for r in rows:
        if r in evals:
            continue
        sb3 = f"{r.ratios['x SB3']:.1f}" if "x SB3" in r.ratios else "-"
        lines.append(f"| {r.name} | {r.rate:,.0f} | {sb3} | {r.ratios['x plain']:.1f} | "
                     f"{100 * r.ratios['of raw env']:.0f} % | {r.note} |")
    lines += ["", "| evaluation | env steps/s | x one-at-a-time (same policy) | "
              "x one-at-a-time (torch policy) | notes |", "|---|---:|---:|---:|---|"]
    for r in evals:
        lines.append(f"| {r.name.removeprefix('eval: ')} | {r.rate:,.0f} | "
                     f"{r.ratios['x sequential']:.2f} | {r.ratios['x sequential torch']:.2f} | "
                     f"{r.note} |")
    return "\n".join(lines)


def rows_json(rows: list[Row], cfg: BenchConfig) -> dict[str, Any]:
    return {"config": cfg.model_dump(), "rows": [asdict(r) for r in rows],
            "cpu_count": multiprocessing.cpu_count()}
