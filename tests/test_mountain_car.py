"""The second env family, `mountain-car`, through the runner; `runner list`."""

import json

import pytest
from cliargs import split_argv

from acl_llm.envs import FAMILIES, get_family
from acl_llm.runner.cli import main
from acl_llm.runner.experiment.presets import PRESETS
from acl_llm.runner.experiment.registry import LEARNERS
from acl_llm.teachers import TEACHERS


def test_family_sets_force_and_gravity_in_place():
    family = get_family("mountain-car")
    env = family.make(family.params(family.default_params), seed=0)
    inner = env.unwrapped
    assert (inner.force, inner.gravity) == (0.001, 0.0025)  # gymnasium's own defaults
    new = family.params({"force": 0.003, "gravity": 0.002})
    assert family.switch(env, new, seed=1) is env
    assert (inner.force, inner.gravity) == (0.003, 0.002)
    assert family.space["force"].harder == "down" and family.space["gravity"].harder == "up"
    env.close()


def test_compare_on_mountain_car_writes_the_whole_run_directory(tmp_path):
    out = tmp_path / "run"
    assert (
        main(
            [
                *split_argv(  # a third of the preset's training: the same files
                    "compare --env mountain-car --preset mountain-car-smoke --teacher rules "
                    "--total-steps 1500 --steps-per-env 500 --test-episodes 2 --out"
                ),
                str(out),
                "--quiet",
            ]
        )
        == 0
    )
    config = json.loads((out / "config.json").read_text())
    assert config["env"] == "mountain-car" and config["preset"] == "mountain-car-smoke"
    for model in ("model1", "model2"):
        for name in ("curriculum.json", "metrics.jsonl", "eval.json", "model.pt", "done.json"):
            assert (out / model / name).exists(), (model, name)
        for stage in json.loads((out / model / "curriculum.json").read_text()):
            assert set(stage["params"]) == {"force", "gravity"}
        evals = json.loads((out / model / "eval.json").read_text())
        assert len(evals) == PRESETS["mountain-car-smoke"]["test_envs"]
        assert all(-200.0 <= e["mean_return"] < 0 for e in evals)
    summary = json.loads((out / "summary.json").read_text())
    assert {"model1", "model2", "delta_mean_return"} <= set(summary)
    assert "force" in (out / "report.md").read_text()
    for png in ("training_curves.png", "test_returns.png"):
        assert (out / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # the saved models evaluate again on the family they were trained on
    assert (
        main(
            [
                "evaluate",
                str(out),
                *split_argv("--test-envs 1 --test-episodes 1 --out"),
                str(tmp_path / "again"),
                "--quiet",
            ]
        )
        == 0
    )
    assert len(json.loads((tmp_path / "again" / "model1" / "eval.json").read_text())) == 1


def test_train_takes_any_familys_parameters(tmp_path):
    out = tmp_path / "train"
    assert (
        main(
            [
                *split_argv(
                    "train --preset mountain-car-smoke --param force=0.003 --steps 600 --test-envs "
                    "1 --test-episodes 1 --out"
                ),
                str(out),
                "--quiet",
            ]
        )
        == 0
    )
    (stage,) = json.loads((out / "curriculum.json").read_text())
    assert stage == {"params": {"force": 0.003, "gravity": 0.0025}, "steps": 600}


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (
            ["compare", "--env", "cartpole"],
            "unknown env family 'cartpole' (known: cart-pole, cart-pole-infeasible",
        ),
        (["train", "--env", "mountain-car", "--param", "force=0.5"], "force: Input should be less"),
        (["train", "--env", "mountain-car", "--param", "wind=1"], "wind: Extra inputs"),
        (["train", "--env", "mountain-car", "--gravity", "-5"], "gravity: Input should be"),
        (["train", "--param", "force"], "expected KEY=VALUE"),
        (["train", "--env", "mountain-car", "--param", "force=strong"], "is not a number"),
        (
            ["compare", "--preset", "mountain-car-smoke", "--teacher-option", "high_return=x"],
            "high_return",
        ),
    ],
)
def test_bad_options_exit_2(tmp_path, capsys, args, message):
    out = tmp_path / "run"
    preset = [] if "--preset" in args else ["--preset", "mountain-car-smoke"]
    assert main([*args, *preset, "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1
    assert not out.exists()


def test_bench_refuses_an_unknown_family(capsys):
    assert main(["bench", "--env", "cartpole", "--quick", "--no-sb3", "--quiet"]) == 2
    assert "unknown env family 'cartpole'" in capsys.readouterr().err


def test_runner_list_names_everything_installed(capsys):
    assert main(["list"]) == 0
    lines = capsys.readouterr().out.splitlines()
    kinds = {
        "teacher": TEACHERS.names(),
        "learner": LEARNERS.names(),
        "env": FAMILIES.names(),
        "preset": list(PRESETS),
    }
    assert len(lines) == sum(len(names) for names in kinds.values())
    for kind, names in kinds.items():
        assert [line.split()[1] for line in lines if line.split()[0] == kind] == names


def test_env_help_lists_the_families(capsys):
    with pytest.raises(SystemExit):
        main(["compare", "--help"])
    assert "lunar-lander, mountain-car" in capsys.readouterr().out


def test_rules_take_their_thresholds_from_the_family():
    from acl_llm.teachers import build_teacher

    car = build_teacher(get_family("mountain-car"), "rules", {}, 0)
    assert car.judge([-100.0] * 3) == "harder"  # solved: -110
    assert car.judge([-200.0] * 4) == "easier"  # flat below low_return -180
    assert car.judge([-170.0] * 4) == "harder"  # flat above it: converged
    lander = build_teacher(get_family("lunar-lander"), "rules", {}, 0)
    assert lander.judge([-100.0] * 3) == "easier" and lander.judge([210.0] * 3) == "harder"
    given = build_teacher(get_family("mountain-car"), "rules", {"high_return": -50.0}, 0)
    assert given.judge([-100.0, -90.0, -80.0]) == "keep"
