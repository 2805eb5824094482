"""summary.json, report.md and its plots, from the files of a run directory."""

from __future__ import annotations

import hashlib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from acl_llm.envs import get_family
from acl_llm.runner.artifacts import integrity, machine, plots, teacher_warnings
from acl_llm.runner.artifacts.rundir import SUMMARY, json_text, read_json, read_jsonl, write_text

MODELS = ("model1", "model2")
#: A model's record on its family's default environment (`RunConfig.default_env_episodes`).
EVAL_DEFAULT = "eval_default.json"
#: What summary.json keeps of each record of eval.json (and of `EVAL_DEFAULT`).
RECORD_KEYS = ("params", "mean_return", "max_return", "min_return", "std_return", "episodes")
#: summary.json keys report.md gives elsewhere than in its "teacher figures" lines: the
#: table's, and for an LLM-taught model those of its `llm_line` (with its decisions).
SAID = ("mean_return", "max_return", "per_env")
LLM_SAID = ("decisions", "llm_decisions", "llm_fallbacks", "llm_label")
#: Curricula longer than this (episode teachers: one entry per episode) are summarised
#: rather than drawn or listed entry by entry.
LONG_CURRICULUM = 40


def summarize(
    out: Path,
    records: Mapping[str, list[dict[str, Any]]],
    defaults: Mapping[str, dict[str, Any]] | None = None,
    extra: dict[str, dict[str, Any]] | None = None,
    notes: dict[str, Any] | None = None,
    *,
    write: bool = True,
) -> dict[str, Any]:
    """The summary of each model's test-set ``records`` (eval.json's) and
    default-environment record (``defaults``); ``extra`` joins each model's entry,
    ``notes`` are top-level keys such as the teacher warnings. With ``write``, written
    at once (`finish`); a run writes it last, after its report."""
    summary: dict[str, Any] = {}
    for name in MODELS:
        per_env = records.get(name)
        if per_env is None:
            continue
        summary[name] = {
            "mean_return": float(np.mean([e["mean_return"] for e in per_env])),
            "max_return": float(np.max([e["max_return"] for e in per_env])),
            "per_env": [{k: e[k] for k in RECORD_KEYS} for e in per_env],
            **(extra or {}).get(name, {}),
        }
    if all(m in summary for m in MODELS):
        summary["delta_mean_return"] = (
            summary["model1"]["mean_return"] - summary["model2"]["mean_return"]
        )
    default = default_env_summary(defaults or {})
    if default:
        summary["default_env"] = default
    summary.update(notes or {})
    summary["machine"] = machine.record()  # where it was made (the CPU kind: machine.kind)
    if write:
        finish(out, summary)
    return summary


def finish(out: Path, summary: dict[str, Any]) -> None:
    """Mark ``out`` finished: its manifest (the sha256 of every file there, see
    `integrity.run_files`, and of ``summary``), then ``summary.json`` itself, last."""
    text = json_text(summary)
    files = integrity.record(out, [n for n in integrity.run_files(out) if n != SUMMARY])
    files[SUMMARY] = hashlib.sha256(text.encode()).hexdigest()
    integrity.write_manifest(out, files)
    write_text(out / SUMMARY, text)


def default_env_summary(found: Mapping[str, dict[str, Any]]) -> dict[str, Any]:
    """Each model's record on the default environment (`EVAL_DEFAULT`) and, with both,
    ``delta_mean_return``: Model 1 - Model 2; empty when no model has one."""
    default: dict[str, Any] = {
        m: {k: found[m][k] for k in RECORD_KEYS} for m in MODELS if m in found
    }
    if all(m in found for m in MODELS):
        default["delta_mean_return"] = (
            found["model1"]["mean_return"] - found["model2"]["mean_return"]
        )
    return default


def default_env_line(summary: dict[str, Any]) -> list[str]:
    """report.md's sentence on the default environment, when the summary has it."""
    default = summary.get("default_env")
    if not default or "delta_mean_return" not in default:
        return []
    first = default[MODELS[0]]
    params = teacher_warnings.params_text(first["params"])
    return [
        "",
        f"Default environment ({params}; {first['episodes']} episodes): "
        + ", ".join(f"{m} {default[m]['mean_return']:.2f}" for m in MODELS)
        + f", difference {default['delta_mean_return']:+.2f}.",
    ]


#: Where a run's numbers are when a grid left its plots out.
NO_PLOTS = (
    "The curves are in `model1/metrics.jsonl` and `model2/metrics.jsonl`, "
    "the test returns in `summary.json`."
)


def plot_training(
    out: Path,
    labels: dict[str, str],
    config: dict[str, Any] | None = None,
    banner: list[str] | None = None,
) -> Path:
    """``training_curves.png`` (see `plots.training_figure`)."""
    runs = {
        m: (read_jsonl(out / m / "metrics.jsonl"), read_json(out / m / "curriculum.json"))
        for m in MODELS
        if (out / m / "metrics.jsonl").exists()
    }
    fig = plots.training_figure(runs, labels, config or {}, banner or [])
    return plots.save(fig, out / "training_curves.png")


def plot_test(
    out: Path, summary: dict[str, Any], labels: dict[str, str], config: dict[str, Any] | None = None
) -> Path:
    """``test_returns.png`` (see `plots.test_figure`), with the summary's warnings."""
    solved = get_family(config["env"]).solved_return if config else None
    fig = plots.test_figure(
        summary,
        {m: labels.get(m, "") for m in MODELS if m in summary},
        config or {},
        solved,
        teacher_warnings.banner(summary),
    )
    return plots.save(fig, out / "test_returns.png")


def llm_line(model: dict[str, Any] | None) -> str | None:
    """``llm: gemma-3-270m (local), 20 decisions (the first environment and 19 after it),
    0 fallbacks`` for a model taught by an LLM teacher: the counts of summary.json, both
    of them (its ``decisions`` are those after the first environment)."""
    if not model or "llm_fallbacks" not in model:
        return None
    name = model.get("llm_label") or model.get("llm_model")
    after = (
        f" (the first environment and {model['decisions']} after it)"
        if "decisions" in model
        else ""
    )
    return (
        f"llm: {name}, {model['llm_decisions']} decisions{after}, "
        f"{model['llm_fallbacks']} fallbacks"
    )


def write_report(
    out: Path,
    config: dict[str, Any],
    summary: dict[str, Any],
    labels: dict[str, str],
    wall_seconds: float | None = None,
    plots: bool = True,
) -> Path:
    """``report.md``: settings, the comparison table, per-env results and both plots
    (without ``plots``, the report says how to draw them: a large grid skips them).

    The figures name each LLM a model asked (`teacher_warnings.model_label`) and carry the
    run's warnings (`teacher_warnings.banner`)."""
    labels = {m: teacher_warnings.model_label(labels.get(m, ""), summary.get(m)) for m in labels}
    if plots:
        plot_training(out, labels, config, teacher_warnings.banner(summary))
        plot_test(out, summary, labels, config)
    lines = [
        "# Curriculum comparison",
        "",
        f"Preset `{config['preset']}`, env `{config['env']}`, seed {config['seed']}: "
        f"P_feedback={config['steps_per_env']}, N_envs={config['n_envs']}, "
        f"T={config['total_steps']}; test set of {config['test_envs']} environments x "
        f"{config['test_episodes']} episodes (seed {config['test_seed']}).",
        "",
        "| model | trained with | mean test return | max test return | environments | steps |",
        "|---|---|---:|---:|---:|---:|",
    ]
    for name in MODELS:
        if name not in summary:
            continue
        cur = read_json(out / name / "curriculum.json")
        s = summary[name]
        lines.append(
            f"| {name} | {labels.get(name, '')} | {s['mean_return']:.2f} | "
            f"{s['max_return']:.2f} | {len(cur)} | {sum(c['steps'] for c in cur)} |"
        )
    lines += default_env_line(summary)
    lines += teacher_warnings.report_lines(summary)
    lines += [f"\n{name}: {line}" for name in MODELS if (line := llm_line(summary.get(name)))]
    if wall_seconds is not None:
        lines += ["", f"Wall time: {wall_seconds:.1f} s."]
    for name in MODELS:
        extra = {
            k: v
            for k, v in summary.get(name, {}).items()
            if k not in (*SAID, *(LLM_SAID if "llm_fallbacks" in summary.get(name, {}) else ()))
            and not isinstance(v, list | dict)
        }
        if extra:
            lines += [
                "",
                f"{name} teacher figures: " + ", ".join(f"{k}={v}" for k, v in extra.items()),
            ]
    for name in MODELS:
        calls = summary.get(name, {}).get("calls")
        if calls:
            lines += ["", f"### {name}: LLM calls", "", *_table(calls)]
    lines += ["", "## Curricula", ""]
    for name in MODELS:
        if not (out / name / "curriculum.json").exists():
            continue
        lines.append(f"**{name}** ({labels.get(name, '')})")
        lines.append("")
        stages = read_json(out / name / "curriculum.json")
        if len(stages) > LONG_CURRICULUM:
            lines += [_long_curriculum(stages), ""]
            continue
        for i, c in enumerate(stages):
            params = ", ".join(f"{k}={v:.3f}" for k, v in c["params"].items())
            lines.append(f"{i}. {params} for {c['steps']} steps")
        lines.append("")
    lines += [
        "## Test environments",
        "",
        "| test env | params | "
        + " | ".join(f"{m} mean | {m} max" for m in MODELS if m in summary)
        + " |",
        "|---|---|" + "---:|---:|" * sum(m in summary for m in MODELS),
    ]
    first = next(m for m in MODELS if m in summary)
    for i, env in enumerate(summary[first]["per_env"]):
        params = ", ".join(f"{k}={v:.2f}" for k, v in env["params"].items())
        cells = " | ".join(
            f"{summary[m]['per_env'][i]['mean_return']:.1f} | "
            f"{summary[m]['per_env'][i]['max_return']:.1f}"
            for m in MODELS
            if m in summary
        )
        lines.append(f"| {i} | {params} | {cells} |")
    figures = ["![training curves](training_curves.png)", "", "![test returns](test_returns.png)"]
    if not plots:
        figures = [f"Plots not drawn (`run_plots = false`, `--no-run-plots`). {NO_PLOTS}"]
    lines += ["", *figures, ""]
    path = out / "report.md"
    write_text(path, "\n".join(lines))
    return path


def _long_curriculum(stages: list[dict[str, Any]]) -> str:
    """One line for a curriculum of many short environments: count and parameter ranges."""
    names = list(stages[0]["params"])
    ranges = ", ".join(
        f"{n} {min(c['params'][n] for c in stages):.3f}..{max(c['params'][n] for c in stages):.3f}"
        f" (mean {np.mean([c['params'][n] for c in stages]):.3f})"
        for n in names
    )
    steps = sum(c["steps"] for c in stages)
    return (
        f"{len(stages)} environments over {steps} steps (see curriculum.json); parameters: {ranges}"
    )


def _table(rows: list[dict[str, Any]]) -> list[str]:
    """A markdown table of dicts sharing the first one's keys."""
    keys = list(rows[0])
    return [
        "| " + " | ".join(keys) + " |",
        "|" + "---|" * len(keys),
        *("| " + " | ".join(f"{r.get(k)}" for k in keys) + " |" for r in rows),
    ]
