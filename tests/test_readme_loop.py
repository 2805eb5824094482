"""The README's "Curricula in your own loop" example runs as written."""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

README = Path(__file__).resolve().parents[1] / "README.md"


def example() -> str:
    text = README.read_text()
    section = text.split("## Curricula in your own loop", 1)[1].split("\n## ", 1)[0]
    blocks = re.findall(r"```python\n(.*?)```", section, flags=re.S)
    return max(blocks, key=len)  # the complete loop (the first block is the signature)


def test_readme_loop_runs_and_builds_a_curriculum(capsys: Any) -> None:
    namespace: dict[str, Any] = {"__name__": "readme_example"}
    exec(compile(example(), "README.md", "exec"), namespace)
    env = namespace["env"]
    assert env.done and len(env.rows) == namespace["TOTAL_STEPS"] // namespace["EVAL_EVERY"]
    assert env.rows[0]["eval_return_mean"] >= -200.0
    assert sum(c["steps"] for c in env.curriculum) == namespace["TOTAL_STEPS"]
    assert env.decisions == namespace["TOTAL_STEPS"] // 500 - 1
    assert str(env.curriculum) in capsys.readouterr().out
