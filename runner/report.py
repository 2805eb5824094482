"""summary.json, report.md and its plots, from the files of a run directory."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from .rundir import read_json, read_jsonl, write_json

MODELS = ("model1", "model2")
#: Curricula longer than this (episode teachers: one entry per episode) are summarised
#: rather than drawn or listed entry by entry.
LONG_CURRICULUM = 40


def summarize(out: Path, extra: dict[str, dict[str, Any]] | None = None) -> dict[str, Any]:
    """Write ``summary.json`` from each model's ``eval.json``; returns it."""
    summary: dict[str, Any] = {}
    for name in MODELS:
        path = out / name / "eval.json"
        if not path.exists():
            continue
        per_env = read_json(path)
        summary[name] = {
            "mean_return": float(np.mean([e["mean_return"] for e in per_env])),
            "max_return": float(np.max([e["max_return"] for e in per_env])),
            "per_env": [
                {k: e[k] for k in ("params", "mean_return", "max_return", "min_return",
                                   "std_return", "episodes")}
                for e in per_env
            ],
            **(extra or {}).get(name, {}),
        }
    if all(m in summary for m in MODELS):
        summary["delta_mean_return"] = summary["model1"]["mean_return"] - summary["model2"][
            "mean_return"
        ]
    write_json(out / "summary.json", summary)
    return summary


def plot_training(out: Path, labels: dict[str, str]) -> Path:
    """Evaluation return during training, red dashed lines where the environment changed."""
    models = [m for m in MODELS if (out / m / "metrics.jsonl").exists()]
    fig, axes = plt.subplots(len(models), 1, figsize=(9, 3.2 * len(models)), squeeze=False)
    for ax, name in zip(axes[:, 0], models, strict=True):
        rows = read_jsonl(out / name / "metrics.jsonl")
        steps = np.array([r["step"] for r in rows])
        mean = np.array([r["eval_return_mean"] for r in rows])
        ax.plot(steps, mean, color="tab:blue", label="eval return (mean)")
        ax.fill_between(
            steps,
            [r["eval_return_min"] for r in rows],
            [r["eval_return_max"] for r in rows],
            color="tab:blue",
            alpha=0.2,
            label="min..max",
        )
        boundary = 0
        stages = read_json(out / name / "curriculum.json")
        for stage in stages[:-1] if len(stages) <= LONG_CURRICULUM else []:
            boundary += stage["steps"]
            ax.axvline(boundary, color="red", linestyle="--", linewidth=1)
        ax.set_title(f"{name}: {labels.get(name, '')}")
        ax.set_xlabel("training step")
        ax.set_ylabel("evaluation return")
        ax.legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    path = out / "training_curves.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_test(out: Path, summary: dict[str, Any], labels: dict[str, str]) -> Path:
    """Mean (top) and max (bottom) return of both models on every test environment."""
    models = [m for m in MODELS if m in summary]
    fig, axes = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    n = len(summary[models[0]]["per_env"])
    x = np.arange(n)
    width = 0.8 / max(1, len(models))
    for k, name in enumerate(models):
        per_env = summary[name]["per_env"]
        for ax, key in zip(axes, ("mean_return", "max_return"), strict=True):
            ax.bar(x + k * width, [e[key] for e in per_env], width,
                   label=f"{name} ({labels.get(name, '')})")
    for ax, title in zip(axes, ("mean return", "max return"), strict=True):
        ax.axhline(200, color="gray", linestyle=":", linewidth=1)
        ax.set_ylabel(title)
        ax.legend(fontsize=8)
    axes[1].set_xticks(x + width * (len(models) - 1) / 2, [f"test {i}" for i in range(n)])
    fig.tight_layout()
    path = out / "test_returns.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def llm_line(model: dict[str, Any] | None) -> str | None:
    """``llm: N decisions, K fallbacks`` for a model taught by an LLM teacher."""
    if not model or "llm_fallbacks" not in model:
        return None
    return f"llm: {model['llm_decisions']} decisions, {model['llm_fallbacks']} fallbacks"


def write_report(out: Path, config: dict[str, Any], summary: dict[str, Any],
                 labels: dict[str, str], wall_seconds: float | None = None) -> Path:
    """``report.md``: settings, the comparison table, per-env results and both plots."""
    plot_training(out, labels)
    plot_test(out, summary, labels)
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
    if "delta_mean_return" in summary:
        delta = summary["delta_mean_return"]
        lines += ["", f"Model 1 - Model 2 mean test return: **{delta:+.2f}**"]
    lines += [f"\n{name}: {line}" for name in MODELS if (line := llm_line(summary.get(name)))]
    if wall_seconds is not None:
        lines += ["", f"Wall time: {wall_seconds:.1f} s."]
    for name in MODELS:
        extra = {k: v for k, v in summary.get(name, {}).items()
                 if k not in ("mean_return", "max_return", "per_env")
                 and not isinstance(v, list | dict)}
        if extra:
            lines += ["", f"{name} teacher figures: " + ", ".join(
                f"{k}={v}" for k, v in extra.items())]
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
    lines += ["## Test environments", "",
              "| test env | params | " + " | ".join(
                  f"{m} mean | {m} max" for m in MODELS if m in summary) + " |",
              "|---|---|" + "---:|---:|" * sum(m in summary for m in MODELS)]
    first = next(m for m in MODELS if m in summary)
    for i, env in enumerate(summary[first]["per_env"]):
        params = ", ".join(f"{k}={v:.2f}" for k, v in env["params"].items())
        cells = " | ".join(
            f"{summary[m]['per_env'][i]['mean_return']:.1f} | "
            f"{summary[m]['per_env'][i]['max_return']:.1f}"
            for m in MODELS if m in summary
        )
        lines.append(f"| {i} | {params} | {cells} |")
    lines += ["", "![training curves](training_curves.png)", "",
              "![test returns](test_returns.png)", ""]
    path = out / "report.md"
    path.write_text("\n".join(lines))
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
    return (f"{len(stages)} environments over {steps} steps (see curriculum.json); "
            f"parameters: {ranges}")


def _table(rows: list[dict[str, Any]]) -> list[str]:
    """A markdown table of dicts sharing the first one's keys."""
    keys = list(rows[0])
    return ["| " + " | ".join(keys) + " |", "|" + "---|" * len(keys),
            *("| " + " | ".join(f"{r.get(k)}" for k in keys) + " |" for r in rows)]
