"""``runner benchmark``: a sweep of teachers x challenges x seeds, and its table."""

from __future__ import annotations

import argparse
import shlex
from pathlib import Path
from typing import Any

from acl_llm.runner.cli.grid import AGAIN, print_result
from acl_llm.runner.cli.signals import GracefulStop


def add_parsers(sub: Any) -> None:
    b = sub.add_parser("benchmark", help="teachers x challenges x seeds: a sweep and its table")
    b.add_argument("--spec", type=Path, required=True, help="TOML file of the sweep's grid")
    b.add_argument("--out", type=Path, required=True, help="benchmark directory to write")
    b.add_argument("--force", action="store_true", help="redo cells run with other settings")
    b.add_argument("--quiet", action="store_true", help="no progress bar, warnings only")
    b.add_argument("--no-tensorboard", action="store_true", help="write no TensorBoard logs")
    b.set_defaults(run=cmd_benchmark)


def cmd_benchmark(args: argparse.Namespace) -> int:
    from acl_llm.runner.grid import benchmark
    from acl_llm.runner.grid.execute import ExecutorSpec
    from acl_llm.runner.grid.sweep import load_spec, run_sweep

    grid, executor = load_spec(args.spec)
    command = "runner " + shlex.join(args.argv)
    with GracefulStop(then=AGAIN) as stop:  # as runner sweep: a SIGTERM stops the workers too
        result = run_sweep(
            grid,
            ExecutorSpec.model_validate(executor),
            args.out,
            force=args.force,
            quiet=args.quiet,
            command=command,
            stop_requested=stop.requested,
        )
    counts = (
        f"{result['cells']} cells: ran {result['ran']}, reused {result['reused']}, "
        f"failed {len(result['failed'])}"
    )
    print_result(result, counts, args.out)
    benchmark.write(args.out, result, command)
    print(f"benchmark: {args.out / 'benchmark.md'}")
    return 1 if result["failed"] else 0
