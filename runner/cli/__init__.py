"""The ``runner`` command: one module per command, the shared flags in `flags`.

Only this package turns errors into messages and exit codes (`errors`): 2 for input
refused before work starts, 1 for a failure during the work.

The parser is built from the typed configs and the registries' entry-point metadata
alone: torch, scipy, matplotlib, litellm and the TensorBoard writer load inside the
command that uses them, so help, ``runner list`` and argument errors answer at once
(``tests/test_cli_startup.py`` keeps it so; ``benchmarks/startup.py`` times it).
"""

from __future__ import annotations

import argparse
import logging
import sys
import time
from collections.abc import Sequence
from importlib import metadata

from acl_llm.runner.artifacts import tensorboard
from acl_llm.runner.cli import (
    bench,
    benchmark,
    compare,
    grid,
    listing,
    probe,
    studyfiles,
    train,
)
from acl_llm.runner.cli.errors import run_command
from acl_llm.runner.cli.llm_flags import DefaultsFormatter

log = logging.getLogger("acl_llm")

#: The command modules, in the order ``runner --help`` lists their commands.
MODULES = (compare, train, grid, benchmark, studyfiles, bench, probe, listing)


def version() -> str:
    """The installed package's version: pyproject.toml's ``version``, its one source."""
    try:
        return metadata.version("acl-llm")
    except metadata.PackageNotFoundError:  # run from a source tree that was never installed
        return "unknown (not installed)"


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="runner", description="Automatic curriculum learning runs.")
    ap.add_argument("--version", action="version", version=f"%(prog)s (acl-llm) {version()}")
    sub = ap.add_subparsers(dest="command", required=True)
    for module in MODULES:
        module.add_parsers(sub)
    for command in sub.choices.values():
        command.formatter_class = DefaultsFormatter
        command.add_argument("--debug", action="store_true", help="tracebacks of errors")
    return ap


def checked_run(args: argparse.Namespace) -> int:
    """The command's input checks (`checks`: no heavy import), then torch's thread count
    (``--threads``), then the command.

    Args:
        args: the parsed command line (``check`` and ``run`` set by the command's parser).

    Returns:
        The command's exit code.
    """
    check = getattr(args, "check", None)
    if check is not None:
        check(args)
    if getattr(args, "threads", None):
        import torch

        torch.set_num_threads(args.threads)
    return int(args.run(args))


def main(argv: Sequence[str] | None = None) -> int:
    args = parser().parse_args(argv)
    args.argv = list(sys.argv[1:] if argv is None else argv)
    logging.basicConfig(
        level=logging.WARNING if args.quiet else logging.INFO,
        format="%(levelname)s %(name)s: %(message)s",
    )
    started = time.perf_counter()
    with tensorboard.turned_off(getattr(args, "no_tensorboard", False)):
        code = run_command(args, lambda: checked_run(args))
    if code or not getattr(args, "timed", True):  # runner list: no timing line
        return code
    log.info("%s finished in %.1f s", args.command, time.perf_counter() - started)
    return code
