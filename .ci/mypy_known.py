"""`python -m mypy` (pyproject.toml's [tool.mypy]) against the errors known and left.

.ci/mypy-known.txt lists the errors left in files that are being moved and refactored,
one a line as ``path: message  [code]`` (no line number, so edits above do not shift
it). This prints mypy's report with the source paths (``envs/space.py``, not the
``.ci/mypy_path/acl_llm/envs/space.py`` mypy imports through) and fails on an error the
list does not hold, on a listed error that is gone (delete its line), and when mypy
itself fails. With an empty list it is plain `python -m mypy`.
"""

from __future__ import annotations

import re
import subprocess
import sys
from collections import Counter
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
KNOWN = ROOT / ".ci" / "mypy-known.txt"
LINKS = ".ci/mypy_path/acl_llm/"
ERROR = re.compile(r"^(?P<path>[^:\s]+):\d+: error: (?P<message>.*)$")


def main() -> int:
    done = subprocess.run(
        [sys.executable, "-m", "mypy", "--no-error-summary"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        check=False,
    )
    report = done.stdout.replace(LINKS, "")
    sys.stdout.write(report)
    sys.stderr.write(done.stderr)
    found = Counter(
        f"{m['path']}: {m['message']}" for m in map(ERROR.match, report.splitlines()) if m
    )
    if done.returncode not in (0, 1) or (done.returncode == 1) != bool(found):
        print(f"mypy failed (exit {done.returncode})", file=sys.stderr)
        return done.returncode or 1
    lines = KNOWN.read_text().splitlines() if KNOWN.exists() else []
    known = Counter(s for s in lines if s.strip() and not s.startswith("#"))
    new, gone = found - known, known - found
    for error in sorted(new.elements()):
        print(f"new mypy error: {error}", file=sys.stderr)
    for error in sorted(gone.elements()):
        print(f"fixed, delete from {KNOWN.relative_to(ROOT)}: {error}", file=sys.stderr)
    left = sum((found & known).values())
    print(f"mypy: {sum(new.values())} new, {sum(gone.values())} gone, {left} known and left")
    return 1 if new or gone else 0


if __name__ == "__main__":
    sys.exit(main())
