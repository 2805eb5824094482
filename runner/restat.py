"""The robust statistics of studies whose run directories are gone, from their study.json.

``python -m acl_llm.runner.restat STUDY.json ... [--json OUT.json]`` recomputes each
group's ``robust`` statistics (`aggregate.robust`) from what the study.json stores, and
prints, per preset, the Markdown section `runner study` writes today. A study.json
written before the per-test-env values were stored (``per_env_mean_return``) gives the
statistics over seeds only: no IQM over runs x test envs, no performance profile.
The study.json files are not changed; ``--json`` writes the recomputed statistics.

A directory instead of a file (a study's ``--out``, or a copy of its small files) is
aggregated from its finished runs, whatever is still missing, and gets a fresh
``study.json``, ``study.md`` and plots: the state of a study that has not finished.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from . import stats_report
from .aggregate import aggregate, find_runs, is_complete, machine, restat, write_study
from .rundir import read_json, write_json
from .study import STUDY_CONFIG, StudyConfig, plan


def recompute(paths: Sequence[Path]) -> dict[str, dict[str, Any]]:
    """Preset -> teacher label -> (study file, recomputed statistics), in input order."""
    out: dict[str, dict[str, Any]] = {}
    for path in paths:
        for group in _groups(Path(path)):
            preset = group["config"]["preset"]
            out.setdefault(preset, {})[group["label"]] = {
                "study": Path(path).name,
                "baseline": group["baseline"],
                "robust": group["robust"],
            }
    return out


def _groups(path: Path) -> list[dict[str, Any]]:
    if not path.is_dir():
        return list(restat(read_json(path))["groups"])
    runs = find_runs(path / "runs")
    if (path / STUDY_CONFIG).exists():  # in the order `runner study` aggregates them
        jobs = plan(StudyConfig.model_validate(read_json(path / STUDY_CONFIG)), path)
        runs = [job.out for job in jobs if is_complete(job.out)]
    result = {"finished_runs": len(runs), "machine": machine(), **aggregate(runs, root=path)}
    return list(write_study(path, result)["groups"])


def markdown(results: dict[str, dict[str, Any]]) -> str:
    """One robust-statistics section per preset."""
    lines = []
    for preset, groups in results.items():
        rows = [(label, g["baseline"], g["robust"]) for label, g in groups.items()]
        section = stats_report.markdown(rows)
        lines += [f"### `{preset}`", "", *section[2:]]  # the section without its heading
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m acl_llm.runner.restat", description=__doc__)
    ap.add_argument(
        "studies", nargs="+", type=Path, help="study.json files, or study directories to aggregate"
    )
    ap.add_argument("--json", type=Path, help="write the recomputed statistics here")
    args = ap.parse_args(argv)
    try:
        results = recompute(args.studies)
    except (OSError, ValueError, KeyError) as exc:
        print(f"restat: error: {exc}", file=sys.stderr)
        return 2
    if args.json is not None:
        write_json(args.json, results)
    print(markdown(results))
    return 0


if __name__ == "__main__":
    sys.exit(main())
