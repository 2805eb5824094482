"""A model that cannot be reached at the first decision stops the run before training
(exit 1, naming the model, host:port and what was tried, ``--out`` left as it was, so the
same command runs again); a later outage keeps the
fallback, and the summary line and report.md count decisions and fallbacks."""

from __future__ import annotations

import json
import logging

from cliargs import split_argv
from llm_server import FakeLLMServer, answer, closed_port, status

from acl_llm.runner.cli import main

#: A smoke run at a third of the preset's steps: its 3 environments (3 decisions) of 500.
SMOKE = split_argv(
    "--preset smoke --quiet --test-envs 2 --test-episodes 2 --total-steps 1500 --steps-per-env 500"
)
QUICK = split_argv(
    "--timeout 1 --teacher-option backoff_base=0.01 --teacher-option backoff_max=0.02"
)


def test_a_closed_port_stops_before_training_with_exit_1(tmp_path, capsys, caplog):
    port = closed_port()
    out = tmp_path / "run"
    command = [
        "compare",
        *SMOKE,
        *QUICK,
        *split_argv("--teacher llm --model openai/fake --api-base"),
        f"http://127.0.0.1:{port}/v1",
        "--out",
        str(out),
    ]
    with caplog.at_level(logging.WARNING):
        code = main(command)
    assert code == 1
    err = capsys.readouterr().err.splitlines()[-1]  # after the retries' warnings
    assert err.startswith("runner compare: error: model openai/fake"), err
    assert f"127.0.0.1:{port}" in err and "4 attempts" in err and "nothing was trained" in err
    retries = [r.getMessage() for r in caplog.records if "retry" in r.getMessage()]
    assert "retry 1/3" in retries[0] and "retry 3/3" in retries[-1], retries
    assert not out.exists()  # nothing trained: --out as it was, the same command runs again
    with caplog.at_level(logging.WARNING):
        assert main(command) == 1
    assert "4 attempts" in capsys.readouterr().err and not out.exists()


def test_a_later_outage_keeps_the_current_env_and_is_counted(tmp_path, capsys):
    def script(n, messages):  # the first decision answers, every later request is a 500
        return answer(messages) if n == 0 else status(500)

    out = tmp_path / "run"
    with FakeLLMServer(script) as server:
        code = main(
            [
                "compare",
                *SMOKE,
                *QUICK,
                *split_argv("--teacher llm --model openai/fake --api-base"),
                server.url,
                "--out",
                str(out),
            ]
        )
    assert code == 0
    summary = json.loads((out / "summary.json").read_text())["model1"]
    n, k = summary["llm_decisions"], summary["llm_fallbacks"]
    assert n >= 2 and k == n - 1
    line = f"llm: openai/fake, {n} decisions (the first environment and {n - 1} after it), "
    line += f"{k} fallbacks"
    assert line in capsys.readouterr().out
    assert f"model1: {line}" in (out / "report.md").read_text()
