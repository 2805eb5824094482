"""The embedded local LLM: a real llama-cpp-python server, real HTTP, a real model.

These tests need the ``[local]`` extra (CI installs it); without it they are skipped,
except the one that checks the message a user without the extra gets.
"""

import hashlib
import json
import os
import re
import signal
import threading
import time

import pytest
from cliargs import split_argv

from acl_llm.envs import get_family
from acl_llm.runner import local_llm
from acl_llm.runner.cli import main
from acl_llm.teachers.llm import LLMConfig

needs_local = pytest.mark.skipif(
    not local_llm.local_model_installed(), reason="the [local] extra is not installed"
)
# Two decisions of the LLM teacher (the initial one and one after 750 steps).
TINY = split_argv(
    "compare --preset smoke --teacher llm --model local --quiet --steps-per-env 750 "
    "--total-steps 1500 --test-envs 2 --test-episodes 2 --teacher-option "
    "backoff_base=0 --teacher-option retry_attempts=1 --teacher-option "
    "repair_attempts=1 --teacher-option timeout=600"
)
CONTRACT = split_argv(
    "config.json summary.json report.md training_curves.png test_returns.png "
    "local_llm.log local_llm.json"
)
MODEL_FILES = ["curriculum.json", "metrics.jsonl", "eval.json", "model.pt"]


def records(path):
    return [json.loads(line) for line in path.read_text().splitlines()]


def gone(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    return False


def check_run_dir(out):
    for name in CONTRACT:
        assert (out / name).exists(), name
    for model in ("model1", "model2"):
        for name in MODEL_FILES:
            assert (out / model / name).exists(), f"{model}/{name}"
    family = get_family("lunar-lander")
    for model in ("model1", "model2"):
        for stage in json.loads((out / model / "curriculum.json").read_text()):
            family.params(stage["params"])  # every environment trained was valid


@needs_local
def test_compare_with_the_local_model(tmp_path):
    out = tmp_path / "run"
    assert main([*TINY, "--out", str(out)]) == 0
    check_run_dir(out)
    info = json.loads((out / "local_llm.json").read_text())
    assert gone(info["pid"]), "the server outlived the run"
    assert info["model"] == f"openai/{local_llm.LOCAL_ALIAS}"
    assert info["api_base"].startswith("http://127.0.0.1:")
    exchanges = [r for r in records(out / "model1" / "transcript.jsonl") if r["type"] == "exchange"]
    assert exchanges
    for e in exchanges:
        # a completion that came from the model: the server named it, it produced tokens
        assert e["response_model"] == local_llm.LOCAL_ALIAS
        assert e["completion_tokens"] > 0 and e["raw"]
        assert e["response_format"] == "json_object_schema"
    assert "llama" in (out / "local_llm.log").read_text().lower()
    # config.json names the model behind 'local': the shipped file, the server's chat format
    resolved = json.loads((out / "config.json").read_text())["resolved"]["model1"]
    shipped = local_llm.embedded_model_path()
    assert resolved["gguf"] == local_llm.file_facts(shipped)
    assert resolved["gguf"]["name"] == shipped.name and len(resolved["gguf"]["sha256"]) == 64
    assert resolved["chat_format"] == "llama-2"  # the file holds no chat template
    assert resolved["served_as"] == info["model"] and resolved["ctx"] == 4096
    # the server runs on every core this process may use (training waits for it anyway)
    assert resolved["server_threads"] == local_llm.usable_cores()


@needs_local
def test_compare_serves_a_gguf_file_given_with_its_settings(tmp_path):
    out = tmp_path / "run"
    shipped = local_llm.embedded_model_path()
    assert (
        main(
            [
                *TINY,
                "--gguf",
                str(shipped),
                *split_argv("--ctx 2048 --chat-format gemma --server-threads 1 --out"),
                str(out),
            ]
        )
        == 0
    )
    check_run_dir(out)
    resolved = json.loads((out / "config.json").read_text())["resolved"]["model1"]
    assert resolved["gguf"] == {
        "name": shipped.name,
        "size": shipped.stat().st_size,
        "sha256": hashlib.sha256(shipped.read_bytes()).hexdigest(),
    }
    assert (resolved["chat_format"], resolved["ctx"]) == ("gemma", 2048)
    assert resolved["server_threads"] == 1
    assert re.search(r"n_ctx\s+= 2048", (out / "local_llm.log").read_text())
    assert json.loads((out / "local_llm.json").read_text())["chat_format"] == "gemma"
    header = records(out / "model1" / "transcript.jsonl")[0]
    assert header["model"] == f"openai/{local_llm.LOCAL_ALIAS}"


@pytest.mark.parametrize("content", [None, b"", b"GGU", b"not a model at all"])
def test_a_missing_or_non_gguf_file_is_refused_before_anything_is_written(
    tmp_path, capsys, content
):
    bad = tmp_path / "model.gguf"
    if content is not None:
        bad.write_bytes(content)
    out = tmp_path / "run"
    assert main([*TINY, "--gguf", str(bad), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "gguf" in err and ("no such file" in err if content is None else "not a GGUF" in err)
    assert not out.exists() and [p.name for p in tmp_path.iterdir()] == (
        [] if content is None else ["model.gguf"]
    )


def test_local_settings_need_model_local(tmp_path, capsys):
    out = tmp_path / "run"
    assert main([*TINY, "--model", "mock/rules", "--ctx", "2048", "--out", str(out)]) == 2
    assert "ctx: settings of model 'local'" in capsys.readouterr().err
    assert not out.exists()


def test_teachers_sharing_the_server_must_agree_on_its_settings():
    a = LLMConfig(ctx=2048)
    assert local_llm.ServerSettings.common([a, a]).ctx == 2048
    assert local_llm.ServerSettings.common([]) == local_llm.ServerSettings()
    with pytest.raises(ValueError, match="same gguf, ctx"):
        local_llm.ServerSettings.common([a, LLMConfig(ctx=1024)])


def test_the_chat_format_the_server_reports():
    assert local_llm.chat_format_in_log("x\nUsing fallback chat format: llama-2\n") == "llama-2"
    assert local_llm.chat_format_in_log("Guessed chat format: chatml") == "chatml"
    assert (
        local_llm.chat_format_in_log("Using gguf chat template: {{ x }}") == "chat_template.default"
    )
    assert local_llm.chat_format_in_log("nothing said") is None


@needs_local
def test_server_dying_mid_run_falls_back_and_finishes(tmp_path):
    out = tmp_path / "run"
    transcript = out / "model1" / "transcript.jsonl"
    killed: dict[str, int] = {}

    def kill_after_first_answer() -> None:
        deadline = time.monotonic() + 300
        while time.monotonic() < deadline:
            if transcript.exists() and any(r["type"] == "decision" for r in records(transcript)):
                pid = json.loads((out / "local_llm.json").read_text())["pid"]
                os.kill(pid, signal.SIGKILL)
                killed["pid"] = pid
                return
            time.sleep(0.05)

    watcher = threading.Thread(target=kill_after_first_answer, daemon=True)
    watcher.start()
    # moves: the server's grammar holds the answer to the enum, so the first is valid (in
    # the params mode the model may well answer out of bounds, e.g. gravity 0)
    assert main([*TINY, "--answer", "moves", "--out", str(out)]) == 0
    watcher.join(timeout=5)
    assert killed, "the server was never killed"
    check_run_dir(out)
    recs = records(transcript)
    decisions = [r for r in recs if r["type"] == "decision"]
    assert decisions[0]["source"] == "llm"
    assert recs[0]["settings"]["answer"] == "moves"
    assert decisions[-1]["source"] == "fallback"  # connection refused after the kill
    failed = [r for r in recs if r["type"] == "exchange" and r["outcome"] == "call_error"]
    assert failed and all(r["error"] for r in failed)
    # every exchange is recorded: each decision's calls point at recorded exchanges
    calls = {r["call"] for r in recs if r["type"] == "exchange"}
    assert all(set(d["calls"]) <= calls for d in decisions)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["model1"]["llm_fallbacks"] >= 1


def test_without_the_extra_the_message_names_the_ways_forward(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(local_llm, "local_model_installed", lambda: False)
    out = tmp_path / "run"
    assert main([*TINY, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "[local]" in err and "mock/rules" in err and "--model openai/" in err
    assert not out.exists() and not list(tmp_path.iterdir())


def test_shared_server_stretches_the_default_timeout():
    """One server answers K teachers in turn: the default timeout grows with K."""
    from types import SimpleNamespace

    from acl_llm.teachers.llm import LLMConfig

    fake = SimpleNamespace(
        model="openai/gemma-3-270m", api_base="http://127.0.0.1:9/v1", shipped=False
    )
    serving = local_llm.Serving(fake)  # type: ignore[arg-type]
    default = LLMConfig.model_fields["timeout"].default
    one = serving.options({"model": "local"})
    assert one["timeout"] == default and one["api_base"] == fake.api_base
    assert one["response_format"] == "json_object_schema"
    assert serving.options({"model": "local"}, sharers=5)["timeout"] == 5 * default
    assert serving.options({"model": "local", "timeout": 7}, sharers=5)["timeout"] == 7
    LLMConfig.model_validate(serving.options({"model": "local"}, sharers=5))


def test_the_shipped_model_is_asked_no_repairs_unless_told():
    """Repairs never made the shipped 270M answer validly (docs/probe): none by default."""
    from types import SimpleNamespace

    shipped = SimpleNamespace(
        model="openai/gemma-3-270m", api_base="http://127.0.0.1:9/v1", shipped=True
    )
    serving = local_llm.Serving(shipped)  # type: ignore[arg-type]
    assert serving.options({"model": "local"})["repair_attempts"] == local_llm.SHIPPED_REPAIRS
    assert serving.options({"model": "local", "repair_attempts": 2})["repair_attempts"] == 2
    own = local_llm.Serving(SimpleNamespace(**{**vars(shipped), "shipped": False}))  # type: ignore[arg-type]
    assert "repair_attempts" not in own.options({"model": "local"})  # the teacher's default
    assert LLMConfig.model_validate(own.options({"model": "local"})).repair_attempts == 2
