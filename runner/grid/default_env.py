"""The family's default environment in studies: each teacher against its baseline there.

A run whose config sets ``default_env_episodes`` evaluates both models on the family's
default environment too (``modelN/eval_default.json``); its ``summary.json`` holds both
mean returns under ``default_env``. Over a study's seeds, `group_values` collects them
per group (teacher), and `study_block` compares them: the paired difference Model 1 -
Model 2 with its t interval and paired t-test, the paired p-values adjusted over the
study's teachers by Benjamini-Hochberg (`scipy.stats.false_discovery_control`), and the
robust statistics of `stats.compare_arms` (IQM difference, P(improvement), minimum
detectable difference). `stats_report.default_env_markdown` writes the section.

Runs without those results add nothing: no ``default_env`` in the group, none in the
study.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from acl_llm.runner.artifacts import teacher_warnings
from acl_llm.runner.artifacts.report import MODELS
from acl_llm.runner.grid.stats import adjust, compare_arms, mean_interval, welch

#: Level of the tests whose adjusted p-values count as resolved differences.
ALPHA = 0.05
#: How the paired p-values are adjusted over the study's teachers.
ADJUSTMENT = "Benjamini-Hochberg (scipy.stats.false_discovery_control)"


def complete(summary: Mapping[str, Any]) -> bool:
    """True when a run's summary holds both models' default-environment results."""
    default = summary.get("default_env")
    return isinstance(default, dict) and "delta_mean_return" in default


def group_values(summaries: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """``{"default_env": ...}`` of a group (summaries sorted by seed) that all hold
    default-environment results: its parameters, episodes and each model's per-seed mean
    return with `mean_interval`; ``{}`` when a run has none."""
    if not summaries or not all(complete(s) for s in summaries):
        return {}
    found = [s["default_env"] for s in summaries]
    first = found[0][MODELS[0]]
    return {
        "default_env": {
            "params": first["params"],
            "episodes": first["episodes"],
            **{m: mean_interval([d[m]["mean_return"] for d in found]) for m in MODELS},
        }
    }


def row(group: Mapping[str, Any]) -> dict[str, Any]:
    """One teacher's comparison on the default environment (a group with `group_values`)."""
    values = group["default_env"]
    model1, model2 = (values[m]["per_seed"] for m in MODELS)
    paired = welch(model1, model2)
    return {
        "label": group["label"],
        "teacher": group["teacher"],
        "baseline": group["baseline"],
        "seeds": list(group["seeds"]),
        "params": values["params"],
        "episodes": values["episodes"],
        "same_run": teacher_warnings.same_run(group),
        "model1": values["model1"],
        "model2": values["model2"],
        "difference": mean_interval(paired["per_seed"]),  # the paired t interval
        "p_paired": paired["p_paired"],
        "robust": compare_arms(model1, model2, effects={}),
    }


def study_block(groups: Sequence[Mapping[str, Any]], alpha: float = ALPHA) -> dict[str, Any]:
    """``{"default_env": ...}``: a `row` per group that has default-environment values,
    each with ``p_adjusted`` (over the rows with a paired p-value; None for the others)
    and ``resolved`` (``p_adjusted`` below ``alpha``); ``{}`` when no group has any."""
    rows = [row(g) for g in groups if "default_env" in g]
    if not rows:
        return {}
    tests = adjust(rows, alpha)
    return {"default_env": {"alpha": alpha, "adjustment": ADJUSTMENT, "tests": tests, "rows": rows}}


def with_study_block(result: dict[str, Any]) -> dict[str, Any]:
    """``result`` (a study's) with its ``default_env`` computed anew from its groups."""
    result.pop("default_env", None)
    result.update(study_block(result["groups"]))
    return result
