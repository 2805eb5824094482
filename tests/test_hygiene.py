"""Bad input: one clear message, exit code 2, nothing written, before any training; an
output directory that cannot be written is refused up front (robust as root: paths under
a file or a device, and /proc, where root may not create anything either)."""

from __future__ import annotations

import json
import shutil
import uuid
from pathlib import Path

import pytest
from cliargs import split_argv

from acl_llm.runner.artifacts import rundir
from acl_llm.runner.cli import main

LLM = ["--teacher", "llm", "--model", "mock/rules"]


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--teacher", "llm", "--model", "notamodel"], "names no provider"),
        (["--teacher", "llm", "--model", "mock/rules?fail=bogus"], "unknown failure mode"),
        (["--teacher", "llm", "--model", "mock/nope"], "unknown mock"),
        ([*LLM, "--temperature", "5"], "temperature: Input should be less than or equal to 2"),
        ([*LLM, "--temperature", "nan"], "temperature"),
        ([*LLM, "--max-tokens", "0"], "max_tokens: Input should be greater than or equal to 1"),
        ([*LLM, "--timeout", "0"], "timeout: Input should be greater than 0"),
        ([*LLM, "--timeout=-inf"], "timeout"),
        ([*LLM, "--prompts", "no-such-dir"], "no-such-dir"),
        ([*LLM, "--api-base", "http://user:pw@127.0.0.1:8080/v1"], "must not hold credentials"),
        ([*LLM, "--teacher-option", "repair_attempts=-1"], "repair_attempts"),
        ([*LLM, "--teacher-option", "retry_attempts=lots"], "retry_attempts"),
        ([*LLM, "--teacher-option", "backoff_base=-1"], "backoff_base"),
        ([*LLM, "--teacher-option", "token_budget=3"], "token_budget"),
        ([*LLM, "--teacher-option", "colour=red"], "colour: Extra inputs are not permitted"),
        (
            split_argv(
                "--teacher llm --model openai/local --api-base http://127.0.0.1:9/v1 "
                "--teacher-option api_key_env=ACL_LLM_TEST_UNSET_KEY"
            ),
            "is not set",
        ),
        (["--teacher", "llm", "--model", "gpt-4o-mini"], "needs OPENAI_API_KEY"),
        (["--teacher", "rules", "--model", "mock/rules"], "model: Extra inputs"),
        (["--teacher", "replay", "--transcript", "missing.jsonl"], "cannot read transcript"),
        (["--teacher", "replay", "--strict"], "strict replay needs a transcript"),
        ([*LLM, "--checkpoint-every", "0"], "checkpoint_every"),
    ],
)
def test_bad_llm_flags_exit_2_and_write_nothing(tmp_path, capsys, monkeypatch, args, message):
    monkeypatch.delenv("OPENAI_API_KEY", raising=False)
    monkeypatch.delenv("ACL_LLM_TEST_UNSET_KEY", raising=False)
    monkeypatch.chdir(tmp_path)
    out = tmp_path / "run"
    assert main(["compare", "--preset", "smoke", "--quiet", "--out", str(out), *args]) == 2
    captured = capsys.readouterr()
    assert message in captured.err and captured.err.count("\n") == 1, captured.err
    assert captured.err.startswith("runner compare: error: ")
    assert not captured.out
    assert list(tmp_path.iterdir()) == []


def test_a_bad_choice_is_argparse_usage_exit_2(tmp_path, capsys):
    out = tmp_path / "run"
    with pytest.raises(SystemExit) as info:
        main(["compare", *LLM, "--response-format", "xml", "--out", str(out)])
    assert info.value.code == 2
    assert "invalid choice: 'xml'" in capsys.readouterr().err
    assert not out.exists()


def unwritable(tmp_path: Path) -> list[Path]:
    """Output paths no one can write, root included."""
    a_file = tmp_path / "a-file"
    a_file.write_text("not a folder")
    return [
        a_file / "run",
        a_file / "deeper" / "run",
        Path("/dev/null/run"),
        Path(f"/proc/acl-llm-{uuid.uuid4().hex}/run"),
    ]


@pytest.mark.parametrize(
    "command",
    [
        ["compare", "--preset", "smoke", *LLM],
        ["train", "--preset", "smoke"],
    ],
)
def test_an_unwritable_out_is_reported_before_training(tmp_path, capsys, command):
    for out in unwritable(tmp_path):
        assert main([*command, "--quiet", "--out", str(out)]) == 2, out
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and str(out) in err, err
        assert "is a file, not a directory" in err or "cannot be written" in err, err
        assert not out.exists()
    assert [p.name for p in tmp_path.iterdir()] == ["a-file"]


def test_an_out_that_is_a_file_is_refused(tmp_path, capsys):
    out = tmp_path / "run"
    out.write_text("precious")
    assert main(["compare", "--preset", "smoke", "--quiet", "--out", str(out)]) == 2
    assert "exists and is not a directory" in capsys.readouterr().err
    assert out.read_text() == "precious"


def test_prepare_leaves_nothing_behind(tmp_path):
    out = tmp_path / "new" / "run"
    assert rundir.prepare(out, force=False) == out
    assert list(tmp_path.iterdir()) == []
    with pytest.raises(rundir.RunDirError, match="cannot be written"):
        rundir.prepare(Path("/proc") / uuid.uuid4().hex, force=False)


def test_resume_of_a_run_dir_with_a_broken_config_exits_2(tmp_path, capsys):
    run = tmp_path / "run"
    run.mkdir()
    (run / "config.json").write_text(json.dumps({"preset": "smoke", "steps_per_env": -1}))
    assert main(["resume", str(run), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "steps_per_env" in err and err.count("\n") == 1
    assert [p.name for p in run.iterdir()] == ["config.json"]
    shutil.rmtree(run)
