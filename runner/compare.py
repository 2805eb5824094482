"""Model 1 (taught) against Model 2 (baseline), as in the paper's Section III."""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from acl_llm.envs import EnvFamily, get_family
from acl_llm.learners import Learner
from acl_llm.teachers import Stage, Teacher, get_teacher

from . import report, rundir
from .config import RunConfig
from .evaluation import evaluate_test_set
from .loop import CurriculumRun
from .registry import make_learner

log = logging.getLogger(__name__)


@dataclass
class ModelSpec:
    """What one model of a comparison is trained with."""

    name: str
    label: str
    teacher: Teacher
    n_envs: int
    total_steps: int


def build_teacher(
    family: EnvFamily, name: str, options: dict[str, Any], seed: int
) -> Teacher:
    """A registered teacher with validated options and its own generator."""
    cls = get_teacher(name)
    config = cls.Config.model_validate(options)
    return cls(family=family, config=config, rng=np.random.default_rng(seed))


def random_order_options(config: RunConfig, curriculum: list[dict[str, Any]]) -> dict[str, Any]:
    """Options of the random-order baseline for Model 1's curriculum."""
    return {
        "stages": [Stage.model_validate(c) for c in curriculum if c["steps"] > 0],
        "steps_per_env": config.steps_per_env if config.baseline_budget == "fixed" else None,
    }


def train_model(
    config: RunConfig,
    family: EnvFamily,
    spec: ModelSpec,
    out: Path,
    *,
    quiet: bool = False,
) -> tuple[Learner, CurriculumRun]:
    """Train one model with its teacher; write curriculum.json, metrics.jsonl, model.pt."""
    out.mkdir(parents=True, exist_ok=True)
    seeds = config.seeds()
    probe = family.make(family.params(family.default_params), 0)
    learner = make_learner(config, probe)
    probe.close()
    spec.teacher.run_dir = out
    run = CurriculumRun(
        family=family,
        learner=learner,
        teacher=spec.teacher,
        env_rng=np.random.default_rng(seeds["envs"]),
        steps_per_env=config.steps_per_env,
        n_envs=spec.n_envs,
        total_steps=spec.total_steps,
        eval_episodes=config.eval_episodes,
        eval_every=config.dqn.eval_every,
    )
    metrics = out / "metrics.jsonl"
    metrics.write_text("")
    with tqdm(total=spec.total_steps, desc=f"{spec.name} ({spec.label})", unit="step",
              disable=quiet, leave=False) as bar:

        def progress(rows: list[dict[str, float]], steps: int) -> None:
            rundir.append_jsonl(metrics, rows)
            bar.update(steps)
            if rows:
                bar.set_postfix(env=int(rows[-1]["env_index"]),
                                ret=f"{rows[-1]['eval_return_mean']:.0f}")

        run.run(progress)
    rundir.write_json(out / "curriculum.json", [s.to_json() for s in run.curriculum])
    learner.save(out / "model.pt")
    return learner, run


def evaluate_model(config: RunConfig, family: EnvFamily, learner: Learner, out: Path) -> None:
    """Evaluate on the test set and write eval.json."""
    test_set = family.test_set(config.test_envs, config.test_seed)
    results = evaluate_test_set(family, learner.act, test_set, config.test_episodes,
                                config.test_seed)
    rundir.write_json(out / "eval.json", results)


def compare(config: RunConfig, out: Path, *, quiet: bool = False) -> dict[str, Any]:
    """Run Model 1 and Model 2, evaluate both, write the whole run directory."""
    started = time.perf_counter()
    family = get_family(config.env)
    seeds = config.seeds()
    teacher1 = build_teacher(family, config.teacher, config.teacher_options, seeds["teacher"])
    if config.baseline != "random":
        get_teacher(config.baseline)  # unknown names fail before anything is written
    rundir.create(out)
    rundir.write_json(out / "config.json", config.model_dump(mode="json"))
    spec1 = ModelSpec("model1", config.teacher, teacher1, config.n_envs, config.total_steps)
    learner1, run1 = train_model(config, family, spec1, out / "model1", quiet=quiet)
    curriculum1 = [s.to_json() for s in run1.curriculum]
    if config.baseline == "random":
        options = random_order_options(config, curriculum1)
        teacher2 = build_teacher(family, "random", options, seeds["baseline"])
        stages = options["stages"]
        budget = sum(config.steps_per_env if options["steps_per_env"] else s.steps
                     for s in stages)
        spec2 = ModelSpec("model2", "random order", teacher2, len(stages), budget)
    else:
        teacher2 = build_teacher(family, config.baseline, config.baseline_options,
                                 seeds["baseline"])
        spec2 = ModelSpec("model2", config.baseline, teacher2, config.n_envs,
                          config.total_steps)
    learner2, run2 = train_model(config, family, spec2, out / "model2", quiet=quiet)
    for learner, name in ((learner1, "model1"), (learner2, "model2")):
        evaluate_model(config, family, learner, out / name)
    extra = {
        "model1": {"teacher": config.teacher, "decisions": run1.decisions, **teacher1.summary()},
        "model2": {"teacher": spec2.label, "decisions": run2.decisions, **teacher2.summary()},
    }
    summary = report.summarize(out, extra)
    labels = {"model1": spec1.label, "model2": spec2.label}
    report.write_report(out, config.model_dump(), summary, labels,
                        wall_seconds=time.perf_counter() - started)
    return summary
