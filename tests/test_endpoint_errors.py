"""An endpoint that answers with an error no retry can fix (a wrong key, a model it does
not have, a request it refuses) stops ``compare`` and ``probe`` at the first call: exit 1,
the cause and the provider's own message, and ``--out`` left as it was (issue 22)."""

from __future__ import annotations

import json

import pytest
from cliargs import split_argv
from llm_server import FakeLLMServer, answer, raw, status

from acl_llm.runner.cli import main

SMOKE = split_argv(
    "--preset smoke --quiet --test-envs 1 --test-episodes 1 --total-steps 1000 --steps-per-env 500"
)
OLLAMA_404 = json.dumps({"error": 'model "llama9" not found, try pulling it first'}).encode()

#: The server's reply, and what the message must say: the cause, then the provider's text.
REFUSALS = {
    "401": (
        status(401, message="Incorrect API key provided: wr***ey"),
        "authentication failed (HTTP 401): Incorrect API key provided",
        "Check the API key",
    ),
    "403": (
        status(403, message="this key may not use model fake"),
        "authentication failed (access denied) (HTTP 403): this key may not use model fake",
        "Check the API key",
    ),
    "404-ollama": (
        raw(OLLAMA_404, 404),
        'model not found (HTTP 404): model "llama9" not found, try pulling it first',
        "ollama pull NAME",
    ),
    "400": (
        status(400, message="Unknown model: fake. Available: llama3"),
        "request refused (bad request or unknown model) (HTTP 400): Unknown model: fake",
        "Check --model",
    ),
}
CASES = pytest.mark.parametrize("case", list(REFUSALS))


def llm(server: FakeLLMServer) -> list[str]:
    return [*split_argv("--model openai/fake --timeout 2 --api-base"), server.url]


@CASES
def test_compare_stops_at_the_first_call_and_leaves_out_as_it_was(tmp_path, capsys, case):
    reply, says, hint = REFUSALS[case]
    out = tmp_path / "run"
    with FakeLLMServer(lambda n, messages: reply) as server:
        command = ["compare", *SMOKE, "--teacher", "llm", *llm(server), "--out", str(out)]
        assert main(command) == 1
        err = capsys.readouterr().err.strip().splitlines()[-1]
        assert err.startswith("runner compare: error: model openai/fake at 127.0.0.1:"), err
        assert says in err and hint in err and "before any training" in err, err
        assert len(server.requests) == 1  # no retry: it cannot help
        assert not out.exists()
        assert main(command) == 1  # the same command again: the same cause, not "not empty"
        assert says in capsys.readouterr().err
        assert len(server.requests) == 2 and not out.exists()


@CASES
def test_probe_names_the_cause_instead_of_counting_invalid_answers(tmp_path, capsys, case):
    reply, says, _ = REFUSALS[case]
    out = tmp_path / "p"
    with FakeLLMServer(lambda n, messages: reply) as server:
        assert main(["probe", *llm(server), "--out", str(out), "--quiet"]) == 1
        err = capsys.readouterr().err.strip().splitlines()[-1]
        assert err.startswith("runner probe: error: model openai/fake at 127.0.0.1:"), err
        assert says in err and "invalid" not in err, err
        assert len(server.requests) == 1 and not out.exists()


def test_probe_without_out_leaves_no_folder_and_an_empty_out_stays_empty(
    tmp_path, capsys, monkeypatch
):
    reply = REFUSALS["404-ollama"][0]
    monkeypatch.chdir(tmp_path)
    empty = tmp_path / "empty"
    empty.mkdir()
    with FakeLLMServer(lambda n, messages: reply) as server:
        assert main(["probe", *llm(server), "--quiet"]) == 1
        assert list(tmp_path.iterdir()) == [empty]  # no probe-openai-fake-params folder
        command = ["compare", *SMOKE, "--teacher", "llm", *llm(server), "--out", str(empty)]
        assert main(command) == 1
    assert empty.is_dir() and not list(empty.iterdir())
    assert "model not found" in capsys.readouterr().err


def test_a_refusal_after_the_model_has_answered_falls_back_as_before(tmp_path, capsys):
    def script(n, messages):  # the first decision answers, every later call is refused
        return answer(messages) if n == 0 else status(401, message="key revoked")

    out = tmp_path / "run"
    with FakeLLMServer(script) as server:
        assert main(["compare", *SMOKE, "--teacher", "llm", *llm(server), "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())["model1"]
    assert summary["llm_fallbacks"] == summary["llm_decisions"] - 1 >= 1
    records = [json.loads(x) for x in (out / "model1" / "transcript.jsonl").open()]
    refused = [r for r in records if r["type"] == "exchange" and r["outcome"] == "call_error"]
    assert refused and all(r["refusal"] == "authentication failed" for r in refused)


def test_a_failed_start_keeps_a_folder_that_held_anything_or_now_holds_results(tmp_path):
    from acl_llm.runner.cli.errors import undone_on_failed_start
    from acl_llm.teachers.llm.failures import EndpointRefused

    def fail_after(write) -> None:
        with pytest.raises(EndpointRefused), undone_on_failed_start(out):
            write()
            raise EndpointRefused("refused")

    out = tmp_path / "study"  # missing before; a cell finished before the refusal
    fail_after(lambda: (out / "cell" / "model1").mkdir(parents=True))
    assert not out.exists()
    fail_after(lambda: [(out / "cell").mkdir(parents=True), (out / "cell" / "done.json").touch()])
    assert (out / "cell" / "done.json").exists()
    out = tmp_path / "taken"  # held a file before: left as it is
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    fail_after(lambda: (out / "config.json").write_text("{}"))
    assert sorted(p.name for p in out.iterdir()) == ["config.json", "notes.txt"]
