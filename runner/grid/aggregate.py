"""Statistics over finished comparison runs: what `runner study` (and later sweeps) report.

Input is any set of finished run directories (each with ``config.json`` and a complete
``summary.json``). Runs whose configs differ only in ``seed`` form one group; for each
group and each measure the result holds the per-seed values, their mean with a 95 %
Student t interval, and the Model 1 - Model 2 difference with its Welch interval and
Welch's t-test p-value; ``robust`` holds the statistics of `stats.compare_arms` on the
mean test return (IQM, P(improvement), power; per test env from each ``summary.json``);
``default_env`` the per-seed mean returns on the family's default environment, when the
runs have them (`default_env`: compared over the study's teachers). `write_study` turns
the result into ``study.json``, ``study.md``, ``study_returns.png`` and
``study_profile.png``.

Only the small files of a run are read (`SMALL_FILES`), never its models: a study's
small files alone (`studyfiles`) give the same aggregate. A run counts as finished only
when those of them its ``manifest.json`` records match their sha256 there.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from acl_llm.envs import get_family
from acl_llm.runner.artifacts import evaluations, integrity, plots, teacher_warnings
from acl_llm.runner.artifacts import machine as hardware
from acl_llm.runner.artifacts.report import MODELS
from acl_llm.runner.artifacts.rundir import (
    OPTIONAL_SMALL_FILES,
    SMALL_FILES,
    read_json,
    write_json,
    write_text,
)
from acl_llm.runner.experiment.config import RunConfig, load_run_config, seedless_key
from acl_llm.runner.grid import default_env, stats_report, versus
from acl_llm.runner.grid.measures import (
    measures_of,
    present,
    run_measures,
)
from acl_llm.runner.grid.stats import PAPER_EFFECTS, compare_arms, mean_interval, welch

log = logging.getLogger(__name__)

#: The paper's single-seed result (LLM teacher minus random order, mean test return).
PAPER_DELTAS = PAPER_EFFECTS
#: The performance profiles of a study, beside its study.md.
PROFILE_PNG = "study_profile.png"


@dataclass(frozen=True)
class RunFiles:
    """The small files of one finished run, each read once."""

    path: Path
    config: RunConfig
    summary: dict[str, Any]

    @property
    def wall_seconds(self) -> float | None:
        timing = self.path / "timing.json"
        return float(read_json(timing)["wall_seconds"]) if timing.exists() else None

    def train_steps(self, model: str) -> int | None:
        """Steps a model trained (chunk teachers may stop at N_envs before T)."""
        path = self.path / model / "curriculum.json"
        return sum(int(c["steps"]) for c in read_json(path)) if path.exists() else None


def read_run(run_dir: Path) -> RunFiles | None:
    """``run_dir``'s config and summary when it is a finished run (a valid config.json and
    a summary.json with both models, and their default-environment results when the
    config asks for them), whose small files match its manifest; else None."""
    try:
        summary = read_json(run_dir / "summary.json")
        config = load_run_config(read_json(run_dir / "config.json"))
    except (OSError, ValueError, AttributeError):
        return None
    if not verified(Path(run_dir)):
        return None
    complete = (
        isinstance(summary, dict)
        and "delta_mean_return" in summary
        and all(
            isinstance(summary.get(m), dict)
            and {"mean_return", "max_return", "per_env"} <= summary[m].keys()
            for m in MODELS
        )
        and (not config.default_env_episodes or default_env.complete(summary))
    )
    return RunFiles(Path(run_dir), config, summary) if complete else None


def verified(run_dir: Path) -> bool:
    """True when the small files ``run_dir``'s manifest records match it (a run written
    before manifests: True); else False, with a warning naming the file."""
    try:
        integrity.verify_run(run_dir, (*SMALL_FILES, *OPTIONAL_SMALL_FILES))
    except integrity.IntegrityError as exc:
        log.warning("%s is not counted as finished: %s", run_dir, exc)
        return False
    return True


def is_complete(run_dir: Path) -> bool:
    """True when ``run_dir`` is a finished run (see `read_run`)."""
    return read_run(run_dir) is not None


def finished_runs(run_dirs: Iterable[Path]) -> list[RunFiles]:
    """The finished ones of ``run_dirs``, in order, each read once (see `read_run`)."""
    return [run for run_dir in run_dirs if (run := read_run(run_dir)) is not None]


def find_runs(root: Path) -> list[Path]:
    """Every finished run directory below ``root``, sorted; never a later evaluation of a
    run (`evaluations.FOLDER`), whose summary.json is not the run's."""
    return sorted(
        p.parent
        for p in Path(root).rglob("summary.json")
        if not evaluations.inside_evaluations(p.parent, root) and is_complete(p.parent)
    )


def aggregate(run_dirs: Iterable[Path | RunFiles], root: Path | None = None) -> dict[str, Any]:
    """Group finished runs by config (all but the seed) and compute the statistics.

    Run paths in the result are relative to ``root`` when given. Unfinished runs raise
    ValueError: callers pick finished ones (`is_complete`, `find_runs`).
    """
    groups: dict[str, list[RunFiles]] = {}
    for run_dir in run_dirs:
        run = run_dir if isinstance(run_dir, RunFiles) else read_run(run_dir)
        if run is None:
            raise ValueError(f"{run_dir} is not a finished run (no complete summary.json)")
        key = seedless_key(run.config)
        groups.setdefault(key, []).append(run)
    result = []
    for members in groups.values():
        members.sort(key=lambda m: m.config.seed)
        config = members[0].config
        solved = get_family(config.env).solved_return
        summaries = [m.summary for m in members]
        measures = [run_measures(s, solved) for s in summaries]
        group: dict[str, Any] = {
            "teacher": config.teacher,
            "baseline": "random order" if config.baseline == "random" else config.baseline,
            "config": config.model_dump(mode="json", exclude={"seed"}),
            "mastered_at": solved,
            "seeds": [m.config.seed for m in members],
            "runs": [os.path.relpath(m.path, root) if root else str(m.path) for m in members],
            "wall_seconds": [m.wall_seconds for m in members],
            "train_steps": {model: [m.train_steps(model) for m in members] for model in MODELS},
            **teacher_warnings.group_notes(summaries),
        }
        keys = measures_of(measures)
        for model in MODELS:
            group[model] = {k: mean_interval([m[model][k] for m in measures]) for k in keys}
        group["difference"] = {
            k: welch([m["model1"][k] for m in measures], [m["model2"][k] for m in measures])
            for k in keys
        }
        group["per_env_mean_return"] = {m: [x[m]["per_env"] for x in measures] for m in MODELS}
        group.update(default_env.group_values(summaries))
        group["robust"] = robust(group)
        result.append(group)
    _label(result)
    kinds = hardware.mixed(run.summary.get("machine") for runs in groups.values() for run in runs)
    if kinds:
        log.warning("%s", hardware.warning(kinds, "runs"))
    return {"groups": result, **({"cpu_kinds": kinds} if kinds else {})}


def robust(group: dict[str, Any]) -> dict[str, Any]:
    """`stats.compare_arms` on a group's per-seed mean test return, and on its per-seed
    per-test-env returns when it holds them (``per_env_mean_return``, every run with the
    same number of test envs): works on a group read back from a study.json too."""
    arms = [group[m]["mean_return"]["per_seed"] for m in MODELS]
    per_env = group.get("per_env_mean_return")
    envs = [per_env[m] for m in MODELS] if per_env else None
    if envs is None or len({len(row) for arm in envs for row in arm}) != 1:
        return compare_arms(*arms)
    return compare_arms(*arms, *envs)


def restat(result: dict[str, Any]) -> dict[str, Any]:
    """``result`` (a study.json's content) with every group's ``robust`` computed anew,
    and the default-environment comparison (`default_env.study_block`)."""
    for group in result["groups"]:
        group["robust"] = robust(group)
    return versus.with_study_block(default_env.with_study_block(result))


def rows(groups: list[dict[str, Any]]) -> list[stats_report.Row]:
    """What `stats_report` takes: label, baseline and robust statistics of each group."""
    return [
        (teacher_warnings.marked(g), g["baseline"], g["robust"]) for g in groups if "robust" in g
    ]


def group_line(group: dict[str, Any]) -> str:
    """One line of a group for the command line: means, difference, robust statistics."""
    line = (
        f"{teacher_warnings.marked(group)} ({len(group['seeds'])} seeds): "
        f"{group['model1']['mean_return']['mean']:.2f}  {group['baseline']}: "
        f"{group['model2']['mean_return']['mean']:.2f}  "
        f"{teacher_warnings.group_difference(group)}"
    )
    return line + (f"; {stats_report.short(group['robust'])}" if "robust" in group else "")


def _label(groups: list[dict[str, Any]]) -> None:
    """``label`` of each group: its row's label (`RunConfig.label`) or the teacher's
    name, numbered when names repeat."""
    names = [g["config"].get("label") or g["teacher"] for g in groups]
    for i, (g, name) in enumerate(zip(groups, names, strict=True)):
        same = [j for j, n in enumerate(names) if n == name]
        g["label"] = name if len(same) == 1 else f"{name} #{same.index(i) + 1}"


def machine() -> dict[str, Any]:
    """What this process runs on, for the record (`artifacts.machine.record`), and the
    threads torch uses here."""
    import torch

    return {**hardware.record(), "torch_threads": torch.get_num_threads()}


def write_study(out: Path, result: dict[str, Any]) -> dict[str, Any]:
    """Write ``study.json``, ``study.md``, ``study_returns.png`` and the profiles (the
    default-environment comparison, `default_env`, computed from the groups first),
    then their sha256 in `integrity.STUDY_MANIFEST`."""
    write_json(out / "study.json", versus.with_study_block(default_env.with_study_block(result)))
    if result["groups"]:
        plot_study(out / "study_returns.png", result["groups"])
        stats_report.plot_profiles(
            out / PROFILE_PNG, rows(result["groups"]), result["groups"][0]["mastered_at"]
        )
    write_text(out / "study.md", study_markdown(result))
    names = [n for n in ("study.json", "study.md", "study_returns.png", PROFILE_PNG)]
    integrity.write_manifest(
        out,
        integrity.record(out, [n for n in names if (out / n).is_file()]),
        integrity.STUDY_MANIFEST,
    )
    return result


def _cell(stat: dict[str, Any], fmt: str = "{:.2f}") -> str:
    text = fmt.format(stat["mean"])
    if stat.get("ci95"):
        lo, hi = stat["ci95"]
        text += f" [{fmt.format(lo)}, {fmt.format(hi)}]"
    return text


def study_markdown(result: dict[str, Any]) -> str:
    """The study as a Markdown page: settings, summary table, per-seed table, plot."""
    groups = result["groups"]
    lines = ["# Curriculum study", ""]
    if result.get("command"):
        lines += [f"Command: `{result['command']}`", ""]
    if result.get("machine"):
        lines += [hardware.line(result["machine"])]
    if mixed := hardware.warning(result.get("cpu_kinds", {}), "runs"):
        lines += ["", f"**Warning:** {mixed}.", ""]
    walls = [w for g in groups for w in g["wall_seconds"] if w is not None]
    if walls:
        lines += [
            f"Wall time of the runs: {sum(walls):.0f} s in total "
            f"({len(walls)} runs, {np.mean(walls):.0f} s each on average)."
        ]
    if result.get("wall_seconds") is not None:
        lines += [
            f"Wall time of this invocation: {result['wall_seconds']:.0f} s "
            f"({result.get('ran', 0)} runs done, {result.get('reused', 0)} reused)."
        ]
    if result.get("failed"):  # a sweep's cells that failed
        lines += [
            "",
            f"**{len(result['failed'])} run(s) failed** and are missing below (the "
            "same command again retries them):",
            "",
        ]
        lines += [f"- `{f['run']}`: {f['error']}" for f in result["failed"]]
    lines += [""]
    for g in groups:
        c = g["config"]
        lines.append(
            f"- **{g['label']}** vs {g['baseline']}: preset `{c['preset']}`, "
            f"P_feedback={c['steps_per_env']}, N_envs={c['n_envs']}, "
            f"T={c['total_steps']}, test set {c['test_envs']} envs x "
            f"{c['test_episodes']} episodes (seed {c['test_seed']}), "
            f"seeds {', '.join(map(str, g['seeds']))}."
        )
    lines += [
        "",
        "Mean over seeds with its 95 % t interval in brackets; the difference is "
        "teacher minus baseline with Welch's interval and t-test p-value, and the p-value of "
        "the paired t-test over seeds (each seed's baseline replays that seed's "
        "environments). A test env is "
        "mastered when its mean return reaches the family's solved return "
        f"({groups[0]['mastered_at']:g} for this family)."
        if groups
        else "",
        "",
    ]
    for key, title in present(groups).items():
        fmt = "{:.2f}" if key == "mastered_share" else "{:.1f}"
        lines += [
            f"## {title[0].upper()}{title[1:]}",
            "",
            "| teacher | baseline | seeds | teacher | baseline | difference | p (Welch) "
            "| p (paired) |",
            "|---|---|---:|---:|---:|---:|---:|---:|",
        ]
        for g in groups:
            d = g["difference"][key]
            same = teacher_warnings.same_run(g)
            p, p_paired = (
                "n/a" if d.get(k) is None or same else f"{d[k]:.3f}"
                for k in ("p_value", "p_paired")
            )
            lines.append(
                f"| {teacher_warnings.marked(g)} | {g['baseline']} | {len(g['seeds'])} | "
                f"{_cell(g['model1'][key], fmt)} | {_cell(g['model2'][key], fmt)} | "
                f"{teacher_warnings.SAME_RUN if same else _cell(d, fmt)} | {p} | "
                f"{p_paired} |"
            )
        lines.append("")
    lines += stats_report.markdown(rows(groups), PROFILE_PNG)
    lines += stats_report.default_env_markdown(result.get("default_env"))
    lines += stats_report.versus_markdown(result.get("versus"))
    presets = {g["config"]["preset"] for g in groups} & PAPER_DELTAS.keys()
    for preset in sorted(presets):
        lines += [
            f"The paper's single-seed result at `{preset}` (LLM teacher minus random "
            f"order, mean test return): {PAPER_DELTAS[preset]:+.2f}.",
            "",
        ]
    lines += teacher_warnings.study_lines(groups)
    lines += [
        "## Per seed",
        "",
        "| teacher | seed | teacher mean | baseline mean | difference | teacher mastered "
        "| baseline mastered | steps (teacher / baseline) | run |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---|",
    ]
    for g in groups:
        for i, seed in enumerate(g["seeds"]):
            m1, m2 = g["model1"], g["model2"]
            difference = (
                teacher_warnings.SAME_RUN
                if teacher_warnings.same_run(g, i)
                else f"{g['difference']['mean_return']['per_seed'][i]:+.1f}"
            )
            lines.append(
                f"| {teacher_warnings.marked(g, i)} | {seed} | "
                f"{m1['mean_return']['per_seed'][i]:.1f} | "
                f"{m2['mean_return']['per_seed'][i]:.1f} | {difference} | "
                f"{m1['mastered_share']['per_seed'][i]:.2f} | "
                f"{m2['mastered_share']['per_seed'][i]:.2f} | "
                f"{g['train_steps']['model1'][i]} / {g['train_steps']['model2'][i]} | "
                f"{g['runs'][i]} |"
            )
    lines += ["", "![study returns](study_returns.png)", ""]
    return "\n".join(lines)


def plot_study(path: Path, groups: list[dict[str, Any]], title: str = "") -> Path:
    """``study_returns.png`` (see `plots.study_figure`)."""
    return plots.save(plots.study_figure(groups, present(groups), title), path)
