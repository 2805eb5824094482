"""Teacher against teacher: every pair of a study's teachers on the same seeds.

Model 1 vs Model 2 measures the value of a teacher's order only (its own environments
shuffled). Here every teacher's Model 1 also meets every other teacher's Model 1 (``dr``,
uniform sampling of the space, among them when the study has it), paired by seed: the
mean of the per-seed differences with its paired t interval and p-value, the IQM
difference and P(improvement) with their bootstrap intervals and the minimum detectable
difference (`stats.compare_arms`). The table also holds each teacher against its own
baseline, and every paired p-value of the table is adjusted together by
Benjamini-Hochberg (`scipy.stats.false_discovery_control`).

Only groups that differ in nothing but the teacher (and its options) are compared, on
the seeds both have; the measure is the mean test return unless another is named.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from itertools import combinations
from typing import Any

from acl_llm.runner.artifacts import teacher_warnings
from acl_llm.runner.grid.default_env import ADJUSTMENT, ALPHA
from acl_llm.runner.grid.stats import adjust, compare_arms, mean_interval, welch

#: Level of the tests whose adjusted p-values count as resolved differences.
#: The uniform-sampling teacher, whose rows come first.
UNIFORM = "dr"
#: The measure a study's table compares (a benchmark compares others too).
MEASURE = "mean_return"


def _arena(group: Mapping[str, Any]) -> str:
    """What two comparable groups share: their config but the teacher."""
    config = {
        k: v for k, v in group["config"].items() if k not in ("teacher", "teacher_options", "label")
    }
    return json.dumps(config, sort_keys=True)


def _per_seed(group: Mapping[str, Any], model: str, measure: str) -> dict[int, float]:
    values = group[model][measure]["per_seed"]
    return dict(zip(group["seeds"], values, strict=True))


def compare(
    label: str, against: str, kind: str, a: Mapping[int, float], b: Mapping[int, float]
) -> dict[str, Any]:
    """One row: ``a`` - ``b`` on the seeds both have."""
    seeds = sorted(a.keys() & b.keys())
    xa, xb = [a[s] for s in seeds], [b[s] for s in seeds]
    paired = welch(xa, xb)
    return {
        "teacher": label,
        "against": against,
        "kind": kind,
        "seeds": seeds,
        "teacher_mean": mean_interval(xa),
        "against_mean": mean_interval(xb),
        "difference": mean_interval(paired["per_seed"]),
        "p_paired": paired["p_paired"],
        "robust": compare_arms(xa, xb, effects={}),
    }


def rows(groups: Sequence[Mapping[str, Any]], measure: str = MEASURE) -> list[dict[str, Any]]:
    """Each teacher against its baseline, then against uniform sampling, then every
    other pair (the first of the two in the study's order as the teacher), on
    ``measure`` (a per-seed measure every group holds)."""
    found: list[dict[str, Any]] = []
    for g in groups:
        if not teacher_warnings.same_run(g):
            row = compare(
                g["label"],
                g["baseline"],
                "baseline",
                _per_seed(g, "model1", measure),
                _per_seed(g, "model2", measure),
            )
            found.append({**row, "preset": g["config"].get("preset")})
    pairs = []
    for a, b in combinations(groups, 2):
        if _arena(a) != _arena(b) or not set(a["seeds"]) & set(b["seeds"]):
            continue
        if a["teacher"] == UNIFORM:  # uniform sampling is always the side compared with
            a, b = b, a
        pairs.append((b["teacher"] != UNIFORM, a, b))
    for other, a, b in sorted(pairs, key=lambda p: p[0]):  # stable: study order kept
        kind = "teacher" if other else "uniform"
        row = compare(
            a["label"],
            b["label"],
            kind,
            _per_seed(a, "model1", measure),
            _per_seed(b, "model1", measure),
        )
        found.append({**row, "preset": a["config"].get("preset")})
    return found


def study_block(
    groups: Sequence[Mapping[str, Any]], alpha: float = ALPHA, measure: str = MEASURE
) -> dict[str, Any]:
    """``{"versus": ...}``: the `rows` on ``measure`` with ``p_adjusted`` (None without a
    paired test) and ``resolved``; ``{}`` when the study has no teacher to compare with
    another."""
    found = rows(groups, measure)
    if not any(r["kind"] != "baseline" for r in found):
        return {}
    tests = adjust(found, alpha)
    return {"versus": {"alpha": alpha, "adjustment": ADJUSTMENT, "tests": tests, "rows": found}}


def with_study_block(result: dict[str, Any]) -> dict[str, Any]:
    """``result`` (a study's) with its ``versus`` table computed anew from its groups."""
    result.pop("versus", None)
    result.update(study_block(result["groups"]))
    return result
