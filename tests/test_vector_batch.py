"""Batched fast-dqn on a vectorized family: one array step for all runs, same results."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from cliargs import split_argv
from wall_time import contents

from acl_llm.envs import get_family
from acl_llm.envs.vector import gather
from acl_llm.learners import DQNConfig, FastDQN, TrainJob, run_episodes, run_episodes_sequential
from acl_llm.runner.cli import main
from acl_llm.runner.experiment.checkpoint import RecordingEnv
from acl_llm.runner.experiment.models import ModelSpec, train_model, train_models
from acl_llm.runner.experiment.presets import resolve
from acl_llm.teachers import build_teacher

CAR = get_family("mountain-car")
EASY = CAR.params({"force": 0.003, "gravity": 0.002})
SMALL = DQNConfig(learning_starts=50, batch_size=16, eval_every=150, target_update_every=40)


class _Opaque(gym.Wrapper):
    """A wrapper that does not declare itself vector-safe: its env steps on its own."""


def _train(envs: list[gym.Env], steps: int, between=None) -> tuple[list[FastDQN], list]:
    """Three runs trained together for ``steps`` steps, in two calls (``between`` them)."""
    learners = FastDQN.for_envs(envs[0], [SMALL.model_copy(update={"seed": s}) for s in range(3)])
    evals = [[CAR.make(EASY, 50 + s)] for s in range(3)]
    logs = []
    for n in (steps // 2, steps - steps // 2):
        jobs = [TrainJob(ln, e, n, ev) for ln, e, ev in zip(learners, envs, evals, strict=True)]
        logs.append(FastDQN.train_together(jobs))
        if between is not None:
            between()
    for first, second in zip(*logs, strict=True):
        first.extend(second)
    return learners, logs[0]


def test_the_vector_step_gives_what_env_by_env_stepping_gives():
    envs = [CAR.make(EASY, s) for s in range(3)]
    # something moves a copy out of the batch's vector: the batch takes it back
    fast, fast_logs = _train(envs, 400, between=lambda: gather([envs[1]]))
    assert fast[0].batch.vector is not None and fast[0].batch.vectored.all()
    assert envs[1].vector is not fast[0].batch.vector  # moved out after the last call
    slow, slow_logs = _train([_Opaque(CAR.make(EASY, s)) for s in range(3)], 400)
    assert not slow[0].batch.vectored.any()
    for a, b in zip(fast_logs, slow_logs, strict=True):
        assert a.episodes == b.episodes and len(a.rows) == 2
        np.testing.assert_array_equal(
            [list(r.values()) for r in a.rows], [list(r.values()) for r in b.rows]
        )
    np.testing.assert_array_equal(fast[0].batch.params, slow[0].batch.params)


def _pump(obs: np.ndarray) -> np.ndarray:
    return np.where(obs[:, 1] >= 0, 2, 0)


def test_evaluation_steps_the_copies_in_one_vector_with_the_same_episodes():
    fast = [CAR.make(EASY, 70 + s) for s in range(4)]
    slow = [_Opaque(CAR.make(EASY, 70 + s)) for s in range(4)]
    got = run_episodes(_pump, fast, episodes=3)
    assert len({id(e.vector) for e in fast}) == 1
    expected = run_episodes_sequential(_pump, slow, episodes=3)
    np.testing.assert_array_equal(got[0], expected[0])
    np.testing.assert_array_equal(got[1], expected[1])
    assert (got[1] < 200).all()  # the flag is reached: episodes of other lengths


def test_recording_env_rebuilds_a_copy_the_batch_stepped():
    envs = [RecordingEnv(CAR.make(EASY, s), s) for s in range(3)]
    _train(envs, 330)  # a few episodes, ending in the middle of one
    rng = np.random.default_rng(0)
    for env in envs:
        copy = RecordingEnv.rebuild(lambda seed: CAR.make(EASY, seed), env.snapshot())
        assert copy.env.vector is not env.env.vector  # the original lives in the batch
        for _ in range(250):
            a = int(rng.integers(3))
            o1, r1, t1, u1, _ = env.step(a)
            o2, r2, t2, u2, _ = copy.step(a)
            assert np.array_equal(o1, o2) and r1 == r2 and (t1, u1) == (t2, u2)
            if t1 or u1:
                assert np.array_equal(env.reset()[0], copy.reset()[0])


def _config(seed: int):
    return resolve(
        "mountain-car-smoke",
        {
            "learner": "fast-dqn",
            "seed": seed,
            "total_steps": 600,
            "steps_per_env": 200,
            "eval_episodes": 1,
            "dqn": {"eval_every": 150, "learning_starts": 100, "buffer_size": 2000},
        },
    )


def _spec(config, teacher: str) -> ModelSpec:
    t = build_teacher(CAR, teacher, {}, config.seeds()["teacher"])
    return ModelSpec("model1", teacher, t, config.n_envs, config.total_steps)


@pytest.mark.parametrize("teacher", ["rules", "dr"])
def test_runs_trained_together_on_one_vector_match_runs_alone(tmp_path, teacher):
    configs = [_config(s) for s in range(3)]
    for c in configs:
        train_model(c, CAR, _spec(c, teacher), tmp_path / f"alone-{c.seed}", quiet=True)
    trained = train_models(
        configs,
        CAR,
        [_spec(c, teacher) for c in configs],
        [tmp_path / f"together-{c.seed}" for c in configs],
        quiet=True,
    )
    batch = trained[0].learner.batch
    assert batch.k == 3 and batch.vector is not None and batch.vector.k == 3
    for c in configs:
        for name in ("curriculum.json", "metrics.jsonl"):
            alone = contents(tmp_path / f"alone-{c.seed}" / name)
            assert alone == contents(tmp_path / f"together-{c.seed}" / name), (c.seed, name)
    metrics = [contents(tmp_path / f"alone-{s}" / "metrics.jsonl") for s in (0, 1)]
    assert metrics[0] != metrics[1]  # the seeds really differ


def test_stop_and_resume_on_the_vector_path_gives_the_same_run(tmp_path, monkeypatch):
    from acl_llm.runner import cli

    args = split_argv(
        "compare --preset mountain-car-smoke --teacher rules --quiet --steps-per-env 600 "
        "--total-steps 1500 --checkpoint-every 300 --test-envs 1 --test-episodes 1 "
        "--default-env-episodes 0"
    )
    whole = tmp_path / "whole"
    assert main([*args, "--out", str(whole)]) == 0
    calls = {"n": 0}
    original = cli.compare.GracefulStop

    class StopSoon(original):
        def requested(self) -> bool:
            calls["n"] += 1
            return calls["n"] == 4

    monkeypatch.setattr(cli.compare, "GracefulStop", StopSoon)
    out = tmp_path / "run"
    assert main([*args, "--out", str(out)]) == 130
    monkeypatch.setattr(cli.compare, "GracefulStop", original)
    assert main(["resume", str(out), "--quiet"]) == 0
    for name in ("model1/curriculum.json", "model1/metrics.jsonl", "summary.json"):
        assert contents(out / name) == contents(whole / name), name
