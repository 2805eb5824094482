"""Secrets, quoting, file modes, safe loading, exit codes and a full disk (issue 12)."""

from __future__ import annotations

import errno
import hashlib
import json
import logging
import os
import shlex
from pathlib import Path

import pytest
import torch
from cliargs import split_argv
from wall_time import contents

from acl_llm.learners import serial
from acl_llm.runner import cli
from acl_llm.runner.cli import main

SMOKE = ["--preset", "smoke", "--quiet", "--test-envs", "2", "--test-episodes", "2"]
SECRET = "SENTINELTOKEN4242"


def every_text(folder: Path) -> str:
    return "".join(
        p.read_bytes().decode("utf-8", "replace") for p in folder.rglob("*") if p.is_file()
    )


def test_credentials_in_a_url_are_never_echoed(tmp_path, capsys):
    out = tmp_path / "run"
    llm = ["compare", *SMOKE, "--teacher", "llm", "--model", "mock/rules", "--out", str(out)]
    for base in (
        f"http://user:{SECRET}@127.0.0.1:9/v1",
        f"http://127.0.0.1:9/v1?api_key={SECRET}&x=1",
    ):
        assert main([*llm, "--api-base", base]) == 2
        captured = capsys.readouterr()
        assert "must not hold credentials" in captured.err, captured.err
        assert SECRET not in captured.err + captured.out and not out.exists()


def test_messages_and_logs_redact_urls(caplog):
    from acl_llm.runner.cli.errors import redact_logs
    from acl_llm.teachers.llm.transcript import redact

    text = f"http://u:{SECRET}@h:1/v1 https://h/x?token={SECRET}&ok=1#sig={SECRET}"
    assert SECRET not in redact(text) and "ok=1" in redact(text)
    redact_logs()
    with caplog.at_level("WARNING"):
        logging.getLogger("acl_llm.test").warning("calling %s", text)
    assert SECRET not in caplog.text and "calling http://[redacted]@h:1/v1" in caplog.text


class Evil:
    """Unpickling this would create a file: a foreign run directory running code."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self):
        return (Path.touch, (self.marker,))


def test_stop_then_resume_command_is_quoted_and_foreign_pickles_refused(
    tmp_path, capsys, monkeypatch
):
    calls = {"n": 0}
    original = cli.compare.GracefulStop

    class StopSoon(original):
        def requested(self) -> bool:
            calls["n"] += 1
            return calls["n"] == 2

    monkeypatch.setattr(cli.compare, "GracefulStop", StopSoon)
    out = tmp_path / "b" / "ctrlc run"
    assert main(["compare", *SMOKE, "--out", str(out)]) == 130
    err = capsys.readouterr().err
    command = err.rsplit("Continue with: ", 1)[1].strip()
    assert shlex.split(command) == ["runner", "resume", str(out)], err
    monkeypatch.setattr(cli.compare, "GracefulStop", original)
    (ckpt,) = (out / "model1" / "checkpoint").glob("ckpt-*")
    marker = tmp_path / "ran-code"
    torch.save({"state": Evil(marker)}, ckpt / "run.pt")
    assert main(["resume", str(out), "--quiet"]) == 2  # it differs from its manifest
    err = capsys.readouterr().err
    assert f"{ckpt / 'run.pt'} does not match the sha256" in err, err
    manifest = json.loads((ckpt / "manifest.json").read_text())  # forged to match it
    manifest["files"]["run.pt"] = hashlib.sha256((ckpt / "run.pt").read_bytes()).hexdigest()
    (ckpt / "manifest.json").write_text(json.dumps(manifest))
    assert main(["resume", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "refused to load" in err and str(ckpt / "run.pt") in err, err
    assert not marker.exists()
    with pytest.raises(serial.UnsafeFile):
        serial.load(ckpt / "run.pt")
    assert not marker.exists()


def test_malformed_params_json_names_the_file_and_the_flag(tmp_path, capsys):
    bad = tmp_path / "params.json"
    bad.write_text('{"gravity": -5,')
    out = tmp_path / "run"
    assert main(["train", *SMOKE, "--params", str(bad), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"--params {bad}: not valid JSON" in err, err
    assert not out.exists()


def test_run_files_are_written_with_one_mode_honouring_the_umask(tmp_path):
    out = tmp_path / "run"
    old = os.umask(0o027)
    try:
        assert (
            main(
                [
                    "compare",
                    *SMOKE,
                    *split_argv("--total-steps 1000 --steps-per-env 500 --out"),
                    str(out),
                ]
            )
            == 0
        )
    finally:
        os.umask(old)
    modes = {str(p.relative_to(out)): p.stat().st_mode & 0o777 for p in out.rglob("*")}
    assert {"config.json", "summary.json", "report.md", "model1/curriculum.json"} <= modes.keys()
    for name, mode in modes.items():
        assert mode == (0o750 if (out / name).is_dir() else 0o640), (name, oct(mode))


@pytest.mark.parametrize(
    "error", [OSError(errno.EIO, "Input/output error"), ValueError("a bug, not bad input")]
)
def test_an_error_during_work_exits_1_and_debug_shows_the_traceback(
    tmp_path, capsys, monkeypatch, error
):
    from acl_llm.runner.experiment import compare

    def fail(*args, **kwargs):
        raise error

    monkeypatch.setattr(compare, "train_models", fail)
    run = ["compare", *SMOKE, "--out", str(tmp_path / "run")]
    assert main([*run, "--force"]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and str(error) in err and "--debug" in err, err
    assert main([*run, "--force", "--debug"]) == 1
    assert "Traceback (most recent call last)" in capsys.readouterr().err
    monkeypatch.setenv("ACL_LLM_DEBUG", "1")
    assert main([*run, "--force"]) == 1
    assert "Traceback (most recent call last)" in capsys.readouterr().err


def test_a_full_disk_at_a_checkpoint_says_so_and_keeps_the_last_good_one(
    tmp_path, capsys, monkeypatch
):
    args = [
        "compare",
        *SMOKE,
        *split_argv("--total-steps 2000 --steps-per-env 1000 --checkpoint-every 500"),
    ]
    whole = tmp_path / "whole"
    assert main([*args, "--out", str(whole)]) == 0
    capsys.readouterr()  # the whole run's own output (its teacher warnings)
    calls = {"n": 0}
    save = serial.save

    def filling(state, path):
        calls["n"] += 1
        if calls["n"] == 3:  # the second checkpoint's learner.pt: half written, then full
            Path(path).write_bytes(b"\0" * 1000)
            raise OSError(errno.ENOSPC, "No space left on device", str(path))
        save(state, path)

    monkeypatch.setattr(serial, "save", filling)
    out = tmp_path / "run"
    assert main([*args, "--out", str(out)]) == 1
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0, err
    folder = out / "model1" / "checkpoint"
    assert "no space left on device" in err and str(folder / ".ckpt-000000001000.tmp") in err
    assert "last good checkpoint (step 500) is kept" in err, err
    assert f"runner resume {shlex.quote(str(out))}" in err, err
    assert not list(folder.glob(".ckpt-*"))
    assert json.loads((folder / "latest.json").read_text())["step"] == 500
    monkeypatch.undo()
    assert main(["resume", str(out), "--quiet"]) == 0
    for name in ("summary.json", "model1/metrics.jsonl", "model2/metrics.jsonl"):
        assert contents(out / name) == contents(whole / name), name
