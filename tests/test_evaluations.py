"""A finished run is immutable: ``runner evaluate`` writes a folder of its own, and studies
read only the run's own files. Unreadable inputs are named, with what is wrong, exit 2."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
from cliargs import split_argv

from acl_llm.runner.cli import main
from acl_llm.runner.grid.aggregate import find_runs

TINY = split_argv(
    "--preset smoke --total-steps 1000 --steps-per-env 500 --n-envs 2 --eval-every "
    "500 --eval-episodes 1 --test-envs 2 --test-episodes 2 --quiet"
)
CELL = "runs/dr/seed-0"


def study(out: Path) -> int:
    return main(["study", *TINY, *split_argv("--teachers dr --seeds 0 --out"), str(out)])


def files(folder: Path) -> dict[str, bytes]:
    """Every file of a run but its later evaluations (and the lock file)."""
    return {
        p.relative_to(folder).as_posix(): p.read_bytes()
        for p in sorted(folder.rglob("*"))
        if p.is_file() and "evaluations" not in p.relative_to(folder).parts and p.name != ".lock"
    }


@pytest.fixture(scope="module")
def studied(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("evaluations") / "study"
    assert study(out) == 0
    return out


def numbers(out: Path) -> list[dict]:
    groups = json.loads((out / "study.json").read_text())["groups"]
    return [{k: v for k, v in g.items() if k != "wall_seconds"} for g in groups]


def test_evaluate_leaves_the_run_as_it_was_and_a_study_reuses_the_same_numbers(studied, capsys):
    run = studied / CELL
    before, groups = files(run), numbers(studied)
    assert main(["evaluate", str(run), "--quiet"]) == 0  # reproduction 3: no --out
    assert main(["evaluate", str(run), "--name", "again", "--test-episodes", "1", "--quiet"]) == 0
    assert files(run) == before  # summary.json, config.json, report.md, plots: byte-identical
    stamped, named = sorted((run / "evaluations").iterdir(), key=lambda p: p.name == "again")
    assert named.name == "again" and stamped.name[:8].isdigit()
    first = json.loads((run / "summary.json").read_text())
    again = json.loads((stamped / "summary.json").read_text())
    for model in ("model1", "model2"):  # the same models on the same test set
        assert again[model]["per_env"] == first[model]["per_env"]
        assert json.loads((named / model / "eval.json").read_text())[0]["episodes"] == 1
    record = json.loads((named / "evaluation.json").read_text())
    assert record["config"]["test_episodes"] == 1 and (named / record["run"]).resolve() == run
    assert find_runs(studied) == [run]  # an evaluation is not a run
    capsys.readouterr()
    assert study(studied) == 0
    assert "ran 0, reused 1" in capsys.readouterr().out
    assert numbers(studied) == groups


@pytest.mark.parametrize("where", [".", "model1", "evaluations/../model2"])
def test_evaluate_refuses_to_write_over_the_run(studied, capsys, where):
    run = studied / CELL
    before = files(run)
    assert main(["evaluate", str(run), "--out", str(run / where), "--quiet"]) == 2
    assert "would write over the files of the finished run" in capsys.readouterr().err
    assert files(run) == before


@pytest.fixture
def run(studied, tmp_path) -> Path:
    """A copy of the study's finished run, to damage."""
    skip = shutil.ignore_patterns("evaluations")
    return Path(shutil.copytree(studied / CELL, tmp_path / "run", ignore=skip))


def refused(argv: list[str], capsys, *words: str) -> str:
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and all(w in err for w in words), err
    assert "Errno" not in err and "miniz" not in err and "PytorchStreamReader" not in err, err
    return err


def test_a_truncated_model_is_named(run, capsys):
    model = run / "model2" / "model.pt"
    model.write_bytes(model.read_bytes()[: model.stat().st_size // 2])
    refused(["evaluate", str(run), "--quiet"], capsys, str(model), "truncated")
    assert not (run / "evaluations").exists()  # refused before anything is made


@pytest.mark.parametrize("name", ["config.json", "summary.json"])
def test_invalid_json_is_named_with_its_line(run, capsys, name):
    (run / name).write_text('{"preset": "smoke",\n  "seed": \n')
    command = "evaluate" if name == "config.json" else "resume"
    before = files(run)
    refused([command, str(run), "--quiet"], capsys, str(run / name), "not valid JSON", "line 3")
    assert files(run) == before


def test_a_config_that_is_not_a_runs_is_named(run, capsys):
    (run / "config.json").write_text('{"preset": "smoke", "n_envs": "many"}\n')
    refused(["evaluate", str(run), "--quiet"], capsys, str(run / "config.json"), "n_envs")


def test_an_invalid_transcript_is_named_with_its_line(tmp_path, capsys):
    transcript = tmp_path / "transcript.jsonl"
    transcript.write_text('{"type": "header"}\n{"type": "decision", \n')
    out = tmp_path / "out"
    argv = ["compare", *TINY, "--teacher", "replay", "--transcript", str(transcript)]
    refused([*argv, "--out", str(out)], capsys, str(transcript), "line 2", "not valid JSON")
    assert not out.exists()


@pytest.mark.parametrize("command", ["compare", "study", "evaluate"])
def test_a_name_too_long_for_the_file_system_is_refused_before_anything_is_made(
    studied, tmp_path, capsys, command
):
    out = tmp_path / "new" / ("x" * 300)
    argv = {
        "compare": ["compare", *TINY, "--out", str(out)],
        "study": ["study", *TINY, "--teachers", "dr", "--seeds", "0", "--out", str(out)],
        "evaluate": ["evaluate", str(studied / CELL), "--out", str(out), "--quiet"],
    }[command]
    refused(argv, capsys, "300 bytes", "at most 255")
    assert not (tmp_path / "new").exists()
