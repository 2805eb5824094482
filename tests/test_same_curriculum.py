"""One mechanism: `runner compare` and a plain loop over `CurriculumEnv` (same seed,
teacher and learner) give the same curriculum, decision for decision.

The loop below is what a user writes: step the learner on the env one step at a time,
report every metrics row, evaluate on copies of the current environment. It builds its
evaluation copies as the runner does (seeds ``seed + 1 + i`` of the training env) and
lets the env cut the running episode at a switch (``switch="now"``), as the runner does.
The runner's learner evaluates at a decision step before its teacher is asked, while a
row the loop reports after that step reaches the next decision only, so the chunk test
puts no evaluation on a decision step (``--eval-every 400`` against P_feedback 1,500).
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import pytest
from cliargs import split_argv

from acl_llm.envs import get_family
from acl_llm.runner.cli import main
from acl_llm.runner.experiment.config import RunConfig, load_run_config
from acl_llm.runner.experiment.registry import make_learners
from acl_llm.teachers import CurriculumEnv, build_teacher


def plain_loop(config: RunConfig) -> CurriculumEnv:
    family, seeds = get_family(config.env), config.seeds()
    teacher = build_teacher(family, config.teacher, config.teacher_options, seeds["teacher"])
    env = CurriculumEnv(
        family,
        teacher,
        horizon=config.steps_per_env,
        seed=seeds["envs"],
        switch="now" if teacher.decides == "chunk" else "episode_end",
        n_envs=config.n_envs,
        total_steps=config.total_steps,
    )
    learner = make_learners([config], env)[0]

    def eval_copies() -> list[Any]:
        seed = env.env_seeds[-1]
        return [family.make(env.params, seed + 1 + i) for i in range(config.eval_episodes)]

    evals, index = eval_copies(), 0
    while not env.done and learner.step < config.total_steps:
        log = learner.train(env, 1, eval_envs=evals)
        for row in log.rows:
            env.report(row)
        if len(env.env_seeds) - 1 != index and teacher.decides == "chunk":
            index = len(env.env_seeds) - 1
            evals = eval_copies()
    return env


def _json(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Rows as metrics.jsonl holds them (NaN written as null)."""
    return [
        {k: None if isinstance(v, float) and math.isnan(v) else v for k, v in r.items()}
        for r in rows
    ]


@pytest.mark.parametrize(
    "teacher",
    [
        ["--teacher", "rules", "--teacher-option", "high_return=-1000", "--eval-every", "400"],
        ["--teacher", "dr"],
    ],
    ids=["rules-chunk", "dr-episode"],
)
def test_runner_and_plain_loop_give_the_same_curriculum(tmp_path: Path, teacher: list[str]) -> None:
    out = tmp_path / "run"
    assert (
        main(
            [
                *split_argv("compare --preset smoke"),
                *teacher,
                *split_argv(
                    "--total-steps 3000 --n-envs 2 --seed 3 --test-envs 1 --test-episodes 1 --out"
                ),
                str(out),
                "--quiet",
            ]
        )
        == 0
    )
    config = load_run_config(json.loads((out / "config.json").read_text()))
    env = plain_loop(config)
    curriculum = json.loads((out / "model1" / "curriculum.json").read_text())
    assert env.curriculum == curriculum
    summary = json.loads((out / "summary.json").read_text())
    assert env.decisions == summary["model1"]["decisions"]
    assert len(curriculum) > 1
    if config.teacher == "rules":  # the loop evaluated as the runner does: the same rows
        lines = (out / "model1" / "metrics.jsonl").read_text().splitlines()
        assert _json(env.rows) == [json.loads(line) for line in lines]
