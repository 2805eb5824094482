"""The ``runner`` command starts without its heavy dependencies: building the parser,
every command's help, ``runner list`` and an argument error import none of torch,
scipy, matplotlib, litellm or the TensorBoard writer (they load inside the commands
that use them). Checked in a fresh interpreter, whose ``sys.modules`` nothing else
has filled; ``benchmarks/startup.py`` times the same commands."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap

HEAVY = ("torch", "scipy", "matplotlib", "litellm", "tensorboardX")

SCRIPT = textwrap.dedent(
    """
    import contextlib, io, json, sys
    from acl_llm.runner.cli import main, parser
    from acl_llm.runner.cli.listing import listing

    ap = parser()
    sub = next(a for a in ap._actions if a.choices and "compare" in a.choices)
    helps = {name: p.format_help() for name, p in sub.choices.items()}
    lines = listing()
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.suppress(SystemExit):
        main(["probe", "--answer", "nonsense"])
    with contextlib.redirect_stdout(io.StringIO()):
        code = main(["list", "--quiet"])
    print(json.dumps({
        "loaded": sorted(m for m in sys.modules if m.split(".")[0] in %r),
        "commands": sorted(helps),
        "listed": lines,
        "list_code": code,
        "error": err.getvalue(),
    }))
    """
)


def test_parser_help_list_and_argument_errors_import_nothing_heavy() -> None:
    env = {**os.environ, "LITELLM_LOCAL_MODEL_COST_MAP": "True"}
    done = subprocess.run(
        [sys.executable, "-c", SCRIPT % (HEAVY,)],
        capture_output=True,
        text=True,
        env=env,
        check=True,
        timeout=120,
    )
    result = json.loads(done.stdout.splitlines()[-1])
    assert result["loaded"] == []
    assert {"compare", "train", "evaluate", "probe", "list", "study"} <= set(result["commands"])
    assert len(result["listed"]) > 10 and result["list_code"] == 0
    # one clean line per entry: a docstring's first sentence, no reST or Markdown markup
    for line in result["listed"]:
        assert "`" not in line and "module docstring" not in line and "\n" not in line, line
    fast = next(ln for ln in result["listed"] if ln.split()[:2] == ["learner", "fast-dqn"])
    assert fast.endswith("without autograd (the default learner).")
    assert "invalid choice: 'nonsense'" in result["error"]
