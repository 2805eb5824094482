"""``runner compare --seeds``: per-seed run dirs as a lone compare writes them, and the
mean with a 95 % t-interval over seeds."""

from __future__ import annotations

import json

import numpy as np
import pytest
from cliargs import split_argv
from scipy import stats

from acl_llm.runner.cli import main

TINY = split_argv(
    "--preset smoke --learner fast-dqn --total-steps 600 --steps-per-env 300 "
    "--eval-every 300 --eval-episodes 1 --test-envs 2 --test-episodes 2 --quiet"
)


def test_compare_seeds_batched_over_workers(tmp_path, capsys):
    out = tmp_path / "sweep"
    assert main(["compare", *TINY, "--out", str(out), "--seeds", "0-2", "--workers", "2"]) == 0
    printed = capsys.readouterr().out
    assert "P(improvement)" in printed and "study.md" in printed
    for seed in range(3):
        run = out / f"seed-{seed}"
        for name in ("config.json", "summary.json", "report.md", "training_curves.png"):
            assert (run / name).exists()
        for model in ("model1", "model2"):
            for name in ("curriculum.json", "metrics.jsonl", "eval.json", "model.pt"):
                assert (run / model / name).exists()
        assert json.loads((run / "config.json").read_text())["seed"] == seed
    # A seed of the sweep is the run that seed gives alone.
    alone = tmp_path / "alone"
    assert main(["compare", *TINY, "--out", str(alone), "--seed", "2", "--no-run-plots"]) == 0
    assert not (alone / "training_curves.png").exists()  # the same numbers, no figures
    assert "Plots not drawn" in (alone / "report.md").read_text()
    for model in ("model1", "model2"):
        for name in ("curriculum.json", "eval.json"):
            assert json.loads((alone / model / name).read_text()) == json.loads(
                (out / "seed-2" / model / name).read_text()
            )
    result = json.loads((out / "study.json").read_text())
    assert result["seeds"]["workers"] == 2 and result["cells"] == 3 and result["ran"] == 3
    (group,) = result["groups"]
    assert group["seeds"] == [0, 1, 2] and group["runs"] == ["seed-0", "seed-1", "seed-2"]
    per_seed = [json.loads((out / f"seed-{s}" / "summary.json").read_text()) for s in range(3)]
    m1 = np.array([s["model1"]["mean_return"] for s in per_seed])
    half = stats.t.ppf(0.975, 2) * m1.std(ddof=1) / np.sqrt(3)
    stat = group["model1"]["mean_return"]
    assert stat["mean"] == pytest.approx(m1.mean())
    assert stat["ci95"] == pytest.approx([m1.mean() - half, m1.mean() + half])
    deltas = [s["delta_mean_return"] for s in per_seed]
    assert group["difference"]["mean_return"]["mean"] == pytest.approx(np.mean(deltas))
    assert len(group["difference"]["mean_return"]["ci95"]) == 2
    report = (out / "study.md").read_text()
    assert "95 %" in report and "seed-1" in report
    robust = group["robust"]  # the robust statistics of runner/grid/stats.py, over the seeds
    assert robust["p_improvement"]["pairs"] == 3 and robust["per_env"]["envs"] == 2
    assert robust["power"]["n"] == 3
    assert "IQM" in report and "MDD" in report and (out / "study_profile.png").exists()


def test_bad_seeds_exit_2(tmp_path, capsys):
    assert main(["compare", *TINY, "--out", str(tmp_path / "x"), "--seeds", "4-1"]) == 2
    assert "--seeds" in capsys.readouterr().err
