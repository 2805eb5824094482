"""How fast ``runner`` answers: best-of-N wall time of commands that do no work.

A developer's benchmark (not part of the installed package, not a test): each command is
started N times as a fresh process, the way a user types it, and the fastest start
counts (the others measure the machine's load as much as the command). Run it from the
repo root, inside the environment the project is installed in:

    python benchmarks/startup.py                     # the runner on PATH, best of 5
    python benchmarks/startup.py --runs 3
    python benchmarks/startup.py --runner OLD/.venv/bin/runner --runner .venv/bin/runner

With several ``--runner`` scripts (two checkouts: before and after a change) the starts
alternate between them, so a load that comes and goes weighs on each alike; a column per
runner. The goals of issues 26 and 39 (on an idle machine): help at most 1.0 s, ``runner
list`` at most 1.5 s, an argument error of any command at most 1.0 s. Run it where no file
or folder called ``none`` exists: the bad arguments name it.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import time

#: (label, arguments, goal in seconds, expected exit code).
COMMANDS = (
    ("runner --help", ["--help"], 1.0, 0),
    ("runner compare --help", ["compare", "--help"], 1.0, 0),
    ("runner list", ["list"], 1.5, 0),
    ("runner probe --answer nonsense", ["probe", "--answer", "nonsense"], 1.0, 2),
    # a bad argument of every command, refused before torch, scipy or matplotlib load
    # (issue 39; tests/test_cli_startup.py checks the modules; "none" names nothing)
    ("compare --teacher none", ["compare", "--teacher", "none", "--out", "none"], 1.0, 2),
    ("compare --preset paper-50kk", ["compare", "--preset", "paper-50kk", "--out", "none"], 1.0, 2),
    ("resume none", ["resume", "none"], 1.0, 2),
    ("train --learner none", ["train", "--learner", "none", "--out", "none"], 1.0, 2),
    ("evaluate none", ["evaluate", "none"], 1.0, 2),
    ("study --teachers rules,none", ["study", "--teachers", "rules,none", "--out", "none"], 1.0, 2),
    (
        "sweep --presets none",
        ["sweep", "--teachers", "rules", "--presets", "none", "--out", "none"],
        1.0,
        2,
    ),
    ("benchmark --spec none.toml", ["benchmark", "--spec", "none.toml", "--out", "none"], 1.0, 2),
    ("study-files none none2", ["study-files", "none", "none2"], 1.0, 2),
    ("bench --env none", ["bench", "--env", "none"], 1.0, 2),
    ("probe --env none", ["probe", "--env", "none"], 1.0, 2),
    ("challenges none", ["challenges", "none"], 1.0, 2),
)


def default_runner() -> str:
    """The installed ``runner`` script beside this interpreter, else the one on PATH."""
    beside = os.path.join(os.path.dirname(sys.executable), "runner")
    found = beside if os.path.exists(beside) else shutil.which("runner")
    if found is None:
        raise SystemExit("no runner script found: pip install -e . first, or give --runner")
    return found


def start(argv: list[str], code: int) -> float:
    """The wall time of one start of ``argv``, which must exit ``code``."""
    env = {**os.environ, "LITELLM_LOCAL_MODEL_COST_MAP": "True"}
    began = time.perf_counter()
    done = subprocess.run(argv, capture_output=True, env=env, check=False)
    took = time.perf_counter() - began
    if done.returncode != code:
        raise SystemExit(
            f"{' '.join(argv)}: exit {done.returncode}, expected {code}: "
            f"{done.stderr.decode(errors='replace')[-500:]}"
        )
    return took


def main() -> int:
    ap = argparse.ArgumentParser(description=(__doc__ or "").split("\n\n", 1)[0])
    ap.add_argument("--runs", type=int, default=5, help="starts per command (default 5)")
    ap.add_argument(
        "--runner",
        action="append",
        help="a runner script to time (repeatable; default: this environment's)",
    )
    args = ap.parse_args()
    runners = args.runner or [default_runner()]
    print(f"best of {args.runs} starts; load average {os.getloadavg()[0]:.1f} on ", end="")
    print(f"{os.cpu_count()} CPUs at the start")
    for i, path in enumerate(runners):
        print(f"[{i}] {path}")
    heads = "".join(f" {f'[{i}] s':>8}" for i in range(len(runners)))
    print(f"{'command':<32}{heads} {'goal s':>7}")
    for label, argv, goal, code in COMMANDS:
        best = [float("inf")] * len(runners)
        for _ in range(args.runs):
            for i, path in enumerate(runners):
                best[i] = min(best[i], start([path, *argv], code))
        cells = "".join(f" {b:>8.2f}" for b in best)
        mark = "" if best[-1] <= goal else "  (last: over the goal)"
        print(f"{label:<32}{cells} {goal:>7.1f}{mark}", flush=True)
    print(f"load average at the end {os.getloadavg()[0]:.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
