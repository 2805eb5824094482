"""Model 1 (taught) against Model 2 (baseline), as in the paper's Section III."""

from __future__ import annotations

import logging
import shutil
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from acl_llm.envs import EnvFamily, get_family
from acl_llm.learners import Learner
from acl_llm.teachers import Stage, Teacher, get_teacher
from acl_llm.teachers.llm import LOCAL_MODEL

from . import checkpoint, local_llm, report, rundir
from .config import RunConfig
from .evaluation import evaluate_test_set, validation_set
from .loop import CurriculumRun
from .registry import make_learner

#: Written last when a model has finished training: its presence means "done".
DONE = "done.json"

log = logging.getLogger(__name__)


@dataclass
class ModelSpec:
    """What one model of a comparison is trained with."""

    name: str
    label: str
    teacher: Teacher
    n_envs: int
    total_steps: int
    #: Evaluate on the fixed validation set (always so for episode teachers).
    validation: bool = False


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


@dataclass
class TrainedModel:
    """A finished model: its learner and what the summary needs of its run."""

    learner: Learner
    curriculum: list[dict[str, Any]]
    decisions: int
    teacher_summary: dict[str, Any]


def _new_learner(config: RunConfig, family: EnvFamily) -> Learner:
    probe = family.make(family.params(family.default_params), 0)
    learner = make_learner(config, probe)
    probe.close()
    return learner


def train_model(
    config: RunConfig,
    family: EnvFamily,
    spec: ModelSpec,
    out: Path,
    *,
    quiet: bool = False,
    resume: bool = False,
    stop_requested: Callable[[], bool] | None = None,
) -> TrainedModel:
    """Train one model with its teacher; write curriculum.json, metrics.jsonl, model.pt.

    With ``resume``, a finished model is loaded instead of trained, and an unfinished
    one continues from its last checkpoint (``out/checkpoint/``), if it has one.
    """
    if resume and (out / DONE).exists():
        learner = _new_learner(config, family)
        learner.load(out / "model.pt")
        done = rundir.read_json(out / DONE)
        return TrainedModel(learner, rundir.read_json(out / "curriculum.json"),
                            done["decisions"], done["teacher_summary"])
    out.mkdir(parents=True, exist_ok=True)
    seeds = config.seeds()
    learner = _new_learner(config, family)
    validation, validation_seed = [], 0
    if spec.validation or spec.teacher.decides == "episode":
        validation, validation_seed = validation_set(family, config.eval_episodes,
                                                     config.test_seed)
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
        validation_set=validation,
        validation_seed=validation_seed,
        checkpoint_every=config.checkpoint_every,
        stop_requested=stop_requested,
    )
    folder = out / "checkpoint"

    def save_checkpoint(r: CurriculumRun) -> None:
        checkpoint.save(folder, r.learner.step, r.state_dict(),
                        lambda path: r.learner.save(path, include_memory=True))

    run.on_checkpoint = save_checkpoint
    metrics = out / "metrics.jsonl"
    latest = checkpoint.latest(folder) if resume else None
    if latest is not None:
        learner.load(latest / "learner.pt")
        run.load_state_dict(checkpoint.load_run_state(latest))
        log.info("%s: resuming from %s at step %d", spec.name, latest.name, learner.step)
        metrics.write_text("")
        rundir.append_jsonl(metrics, run.rows)
    else:
        metrics.write_text("")
    with tqdm(total=spec.total_steps, desc=f"{spec.name} ({spec.label})", unit="step",
              disable=quiet, leave=False, initial=run.steps_done if latest else 0) as bar:

        def progress(rows: list[dict[str, float]], steps: int) -> None:
            rundir.append_jsonl(metrics, rows)
            bar.update(steps)
            if rows:
                bar.set_postfix(env=int(rows[-1]["env_index"]),
                                ret=f"{rows[-1]['eval_return_mean']:.0f}")

        run.run(progress)
    rundir.write_json(out / "curriculum.json", [s.to_json() for s in run.curriculum])
    try:
        rundir.write_json(out / "teacher_state.json", spec.teacher.state_dict())
    except TypeError as exc:  # a teacher whose state is not JSON: the run stands without it
        log.warning("%s: teacher state not saved (not JSON): %s", spec.label, exc)
    learner.save(out / "model.pt")
    result = TrainedModel(learner, [s.to_json() for s in run.curriculum], run.decisions,
                          spec.teacher.summary())
    rundir.write_json(out / DONE, {"decisions": result.decisions,
                                   "teacher_summary": result.teacher_summary})
    shutil.rmtree(folder, ignore_errors=True)
    return result


def evaluate_model(config: RunConfig, family: EnvFamily, learner: Learner, out: Path) -> None:
    """Evaluate on the test set and write eval.json."""
    test_set = family.test_set(config.test_envs, config.test_seed)
    results = evaluate_test_set(family, learner.act, test_set, config.test_episodes,
                                config.test_seed)
    rundir.write_json(out / "eval.json", results)


def uses_local_model(name: str, options: dict[str, Any]) -> bool:
    """True when teacher ``name`` with ``options`` asks for the runner's local LLM."""
    config = get_teacher(name).Config.model_validate(options)
    return getattr(config, "model", None) == LOCAL_MODEL


def compare(
    config: RunConfig,
    out: Path,
    *,
    quiet: bool = False,
    resume: bool = False,
    stop_requested: Callable[[], bool] | None = None,
) -> dict[str, Any]:
    """Run Model 1 and Model 2, evaluate both, write the whole run directory.

    ``resume`` continues a run directory that a stop or a kill left unfinished: finished
    models are reused, an unfinished one goes on from its last checkpoint. A teacher
    asking for model ``local`` gets the embedded LLM, served for the length of the run.
    """
    started = time.perf_counter()
    family = get_family(config.env)
    seeds = config.seeds()
    local = [uses_local_model(config.teacher, config.teacher_options),
             config.baseline != "random"
             and uses_local_model(config.baseline, config.baseline_options)]
    with local_llm.serving(any(local), out) as server:
        options1 = server.options(config.teacher_options) if local[0] else config.teacher_options
        options2 = (server.options(config.baseline_options) if local[1]
                    else config.baseline_options)
        teacher1 = build_teacher(family, config.teacher, options1, seeds["teacher"])
        if config.baseline != "random":
            get_teacher(config.baseline)  # unknown names fail before anything is written
        elif config.baseline_budget == "fixed" and teacher1.decides == "episode":
            raise ValueError(
                f"baseline_budget 'fixed' gives P_feedback steps to each of Model 1's "
                f"environments; {config.teacher} changes them every episode: use 'same'")
        if not resume:
            rundir.create(out)
            rundir.write_json(out / "config.json", config.model_dump(mode="json"))
        server.settle(out)
        opts = {"quiet": quiet, "resume": resume, "stop_requested": stop_requested}
        spec1 = ModelSpec("model1", config.teacher, teacher1, config.n_envs, config.total_steps)
        model1 = train_model(config, family, spec1, out / "model1", **opts)
        if config.baseline == "random":
            options = random_order_options(config, model1.curriculum)
            teacher2 = build_teacher(family, "random", options, seeds["baseline"])
            stages = options["stages"]
            budget = sum(config.steps_per_env if options["steps_per_env"] else s.steps
                         for s in stages)
            # Model 1's environments changed every episode: evaluate Model 2 on the same
            # validation set so the training curves compare.
            spec2 = ModelSpec("model2", "random order", teacher2, len(stages), budget,
                              validation=teacher1.decides == "episode")
        else:
            teacher2 = build_teacher(family, config.baseline, options2, seeds["baseline"])
            spec2 = ModelSpec("model2", config.baseline, teacher2, config.n_envs,
                              config.total_steps)
        model2 = train_model(config, family, spec2, out / "model2", **opts)
    for model, name in ((model1, "model1"), (model2, "model2")):
        if not (resume and (out / name / "eval.json").exists()):
            evaluate_model(config, family, model.learner, out / name)
    extra = {
        "model1": {"teacher": config.teacher, "decisions": model1.decisions,
                   **model1.teacher_summary},
        "model2": {"teacher": spec2.label, "decisions": model2.decisions,
                   **model2.teacher_summary},
    }
    summary = report.summarize(out, extra)
    labels = {"model1": spec1.label, "model2": spec2.label}
    report.write_report(out, config.model_dump(), summary, labels,
                        wall_seconds=time.perf_counter() - started)
    return summary
