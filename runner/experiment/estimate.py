"""How long a run will take on this machine, from a short calibration, said before it starts.

`calibrate` trains the run's own learner on its family's default environment for a few
hundred steps with updates (K runs together, as the executor will train them) and plays
a few greedy episodes: the seconds per training step and per evaluation step measured
here, now, under this machine's load. `estimate` multiplies them by the work a set of
runs holds (`work_of`: training steps of both models, the oracle's branch steps,
evaluation, test and default-environment episodes) and returns an `Estimate`: a line to
print and a record to keep (config.json's ``estimate`` record of a compare, study.json
of a grid).

What is not measured is said so: an LLM teacher's answers (its first answer's time is
logged when it comes, `progress.Watch`), and episode teachers' own fits. Evaluation
episodes are counted at their longest (the family's step limit), so the figure is an
upper bound on that part.
"""

from __future__ import annotations

import logging
import os
import platform
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from acl_llm.envs import get_family
from acl_llm.runner.experiment.config import RunConfig

log = logging.getLogger(__name__)

#: Timed training steps of a calibration (after a warm-up that fills one batch).
CALIBRATION_STEPS = 300
#: Greedy episodes a calibration plays (each on a copy of the default environment).
CALIBRATION_EPISODES = 2
#: Teachers whose answers a calibration cannot time before the run (a model's replies).
UNTIMED_TEACHERS = ("llm",)


@dataclass(frozen=True)
class Speed:
    """What a calibration measured.

    Attributes:
        runs: runs trained together.
        step_s: wall seconds per training step of one run (with its updates).
        act_s: wall seconds per greedy evaluation step.
        episode_steps: the longest an episode can be (the family's step limit).
        seconds: how long the calibration took.
    """

    runs: int
    step_s: float
    act_s: float
    episode_steps: int
    seconds: float


@dataclass(frozen=True)
class Work:
    """What one comparison (Model 1 and Model 2) holds, in steps and decisions."""

    train_steps: int
    eval_steps: int
    test_steps: int
    decisions: int


@dataclass(frozen=True)
class Estimate:
    """A run's expected wall time: ``seconds``, the ``text`` said before the start and the
    ``record`` kept with the run's files."""

    seconds: float
    text: str
    record: dict[str, Any]


def _quick(config: RunConfig, steps: int) -> RunConfig:
    """``config`` with updates from the first full batch, no evaluation and a replay
    memory just large enough (the calibration's, not the run's)."""
    dqn = config.dqn
    quick = dqn.model_copy(
        update={
            "learning_starts": min(dqn.learning_starts, dqn.batch_size),
            "buffer_size": min(dqn.buffer_size, 2 * dqn.batch_size + steps),
            "eval_every": 10**9,
        }
    )
    return config.model_copy(update={"dqn": quick})


def calibrate(config: RunConfig, runs: int = 1, steps: int = CALIBRATION_STEPS) -> Speed:
    """Time ``runs`` learners of ``config`` trained together on the default environment.

    Args:
        config: the run's settings (its env family, learner and network).
        runs: learners trained together, as one process of the executor trains them.
        steps: timed training steps of each (after an untimed warm-up of one batch).

    Returns:
        The measured `Speed`.
    """
    from acl_llm.learners import TrainJob
    from acl_llm.learners.evaluate import run_episodes
    from acl_llm.runner.experiment.registry import make_learners

    started = time.perf_counter()
    family = get_family(config.env)
    quick = _quick(config, steps)
    probe = family.make(family.default(), 0)
    limit = getattr(probe.spec, "max_episode_steps", None)
    learners = make_learners([quick.model_copy(update={"seed": i}) for i in range(runs)], probe)
    probe.close()
    envs = [family.make(family.default(), i + 1) for i in range(runs)]
    pairs = list(zip(learners, envs, strict=True))
    together = type(learners[0]).train_together
    together([TrainJob(lr, env, quick.dqn.batch_size + 1) for lr, env in pairs])  # warm-up
    t0 = time.perf_counter()
    together([TrainJob(lr, env, steps) for lr, env in pairs])
    step_s = (time.perf_counter() - t0) / (runs * steps)
    copies = [family.make(family.default(), 100 + i) for i in range(CALIBRATION_EPISODES)]
    t0 = time.perf_counter()
    _, lengths = run_episodes(learners[0].act, copies)
    act_s = (time.perf_counter() - t0) / max(1, int(lengths.sum()))
    for env in [*envs, *copies]:
        env.close()
    longest = int(limit) if limit else int(lengths.max())
    return Speed(runs, step_s, act_s, max(1, longest), time.perf_counter() - started)


def work_of(config: RunConfig, episode_steps: int) -> Work:
    """The steps of one comparison of ``config``: both models' training (Model 2 given
    Model 1's budget) and the oracle's branches, their evaluations, test sets and
    default-environment episodes (at ``episode_steps`` each), and Model 1's decisions."""
    decisions = config.total_steps // config.steps_per_env
    branch = 0
    if config.teacher == "oracle":
        options = config.teacher_options
        candidates = 3 if options.get("mode", "moves") == "moves" else options.get("candidates", 4)
        branch = decisions * candidates * options.get("repeats", 1) * config.steps_per_env
    points = config.total_steps // config.dqn.eval_every
    eval_steps = 2 * points * config.eval_episodes * episode_steps
    episodes = config.test_envs * config.test_episodes + config.default_env_episodes
    test_steps = 2 * episodes * episode_steps
    return Work(2 * config.total_steps + branch, eval_steps, test_steps, decisions)


def duration(seconds: float) -> str:
    """``about 40 s``, ``about 13 min``, ``about 2 h 05 min``."""
    if seconds < 90:
        return f"about {max(1, round(seconds))} s"
    minutes = round(seconds / 60)
    if minutes < 60:
        return f"about {minutes} min"
    return f"about {minutes // 60} h {minutes % 60:02d} min"


def cpu_name() -> str:
    """The CPU's model name (Linux: from the kernel's cpuinfo), else the platform's."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine() or "unknown CPU"


def estimate(
    pieces: Sequence[tuple[RunConfig, int]], *, workers: int = 1, what: str = ""
) -> Estimate:
    """The wall time of ``pieces`` (a config and the runs trained together with it),
    spread over ``workers`` processes, each kind of piece calibrated once.

    Args:
        pieces: (a representative config, number of runs trained together) per piece.
        workers: processes that run pieces at once (bounded by this machine's cores).
        what: what the runs are, for the line (e.g. ``3 cells``).

    Returns:
        The `Estimate`.
    """
    cores = os.cpu_count() or 1
    speeds: dict[tuple[str, int], Speed] = {}
    total = 0.0
    decisions, untimed = 0, 0
    for config, runs in pieces:
        key = (config.model_dump_json(include={"env", "learner", "learner_options", "dqn"}), runs)
        if key not in speeds:
            speeds[key] = calibrate(config, runs)
        speed = speeds[key]
        work = work_of(config, speed.episode_steps)
        test_s = work.test_steps * speed.act_s / min(cores, 8)
        total += runs * (work.train_steps * speed.step_s + work.eval_steps * speed.act_s + test_s)
        decisions = max(decisions, work.decisions)
        taught = config.teacher in UNTIMED_TEACHERS or config.baseline in UNTIMED_TEACHERS
        untimed += runs * taught
    seconds = total / max(1, min(workers, cores))
    first = next(iter(speeds.values()))
    rate = 1 / first.step_s
    calibration = sum(s.seconds for s in speeds.values())
    note = (
        f"; not counted: the LLM's answers ({untimed} run(s), up to {decisions} decisions each; "
        "the first answer's time is logged when it comes)"
        if untimed
        else ""
    )
    text = (
        f"estimate: {what}{'; ' if what else ''}{duration(seconds)} on this machine "
        f"({cpu_name()}, {cores} cores): measured {rate:,.0f} training steps/s a run "
        f"({first.runs} trained together) in a {calibration:.1f} s calibration, evaluation "
        f"episodes counted at their longest{note}"
    )
    record = {
        "seconds": round(seconds, 1),
        "text": text,
        "cpu": cpu_name(),
        "calibration": [
            {
                "runs": s.runs,
                "train_steps_per_s": round(1 / s.step_s, 1),
                "eval_steps_per_s": round(1 / s.act_s, 1),
                "seconds": round(s.seconds, 3),
            }
            for s in speeds.values()
        ],
        "llm_runs_not_timed": untimed,
    }
    return Estimate(seconds, text, record)
