"""The probe suite: synthetic training reports whose right decision is known.

`build_suite` makes a fixed, seeded list of `ProbeCase`: one `Feedback` each (the first
decision has none), built from the env family's parameter space, so the teacher's own
`PromptBuilder` turns it into the prompt a real run would send. Each case has the right
decision under the paper's rules, and every evaluation-return series is drawn until
the rules written as code (`rules.judge_returns`) agree with it, both on the whole
series and on the points the prompt shows (the default downsampling):

* keep (still learning): a clear climb, a slow climb from a poor start, a climb on a new
  environment after earlier ones;
* harder (converged or high): a plateau at a good return, a return above the solved
  mark, a noisy plateau at a good return;
* easier (flat, poor or oscillating): a flat poor return, wide swings without progress,
  a collapse after a switch to a harder environment (the earlier one was mastered), a
  noisy plateau at a poor return, and the first decision (a beginner's start, easier
  than the middle of every range).

`score` reads an answer by its direction of difficulty: the mean change of
`ParamSpace.difficulty` from the case's reference parameters (the current ones; for the
first decision the middle of every range), within `KEEP_BAND` counting as keep.
Invalid answers (no valid answer after the teacher's repairs) are counted apart.
"""

from __future__ import annotations

import json
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from statistics import median
from typing import Any

import numpy as np

from acl_llm.envs import EnvFamily, EnvParams

from ..base import EnvRecord, Feedback
from ..rules import RuleConfig, judge_returns
from .feedback import FeedbackOptions, downsample_indices
from .moves import start_params

DECISIONS = ("easier", "keep", "harder")
INVALID = "invalid"
#: A mean change of difficulty this small (share of each range) reads as keep.
KEEP_BAND = 0.01
#: Steps between evaluation points in the reports (paper-50k: T_eval 5000, 10 a stage).
EVAL_EVERY = 5000
#: A model whose most common answer takes this share of the suite is flagged constant.
CONSTANT_SHARE = 0.9
#: Accuracy is flagged as chance when a one-sided binomial test against the best
#: constant answer's accuracy gives a p-value of at least this.
CHANCE_P = 0.05


@dataclass(frozen=True)
class ProbeCase:
    name: str
    kind: str
    expected: str
    feedback: Feedback | None  # None: the first decision
    reference: EnvParams


Series = Callable[[np.random.Generator, int], np.ndarray]


def _climb(lo: tuple[float, float], rise: tuple[float, float], noise: float) -> Series:
    def draw(rng: np.random.Generator, n: int) -> np.ndarray:
        start, up = rng.uniform(*lo), rng.uniform(*rise)
        shape = np.linspace(0.0, 1.0, n) ** rng.uniform(0.7, 1.3)
        return start + up * shape + rng.normal(0.0, noise, n)

    return draw


def _plateau(
    level: tuple[float, float], noise: float, drift: tuple[float, float] = (0, 0)
) -> Series:
    def draw(rng: np.random.Generator, n: int) -> np.ndarray:
        base = rng.uniform(*level) + np.linspace(0.0, rng.uniform(*drift), n)
        return base + rng.normal(0.0, noise, n)

    return draw


def _swings(level: tuple[float, float], amplitude: tuple[float, float]) -> Series:
    def draw(rng: np.random.Generator, n: int) -> np.ndarray:
        signs = np.where(np.arange(n) % 2 == 0, 1.0, -1.0) * rng.choice([-1.0, 1.0])
        sag = np.linspace(0.0, -rng.uniform(10.0, 40.0), n)  # no progress: a slight sag
        return rng.uniform(*level) + sag + signs * rng.uniform(*amplitude, n) + rng.normal(0, 8, n)

    return draw


def _collapse(rng: np.random.Generator, n: int) -> np.ndarray:
    start, floor = rng.uniform(40.0, 120.0), rng.uniform(-260.0, -120.0)
    fall = np.minimum(np.arange(n) / rng.uniform(2.0, 4.0), 1.0)
    return start + (floor - start) * fall + rng.normal(0.0, 10.0, n)


#: kind -> (right decision, cases, earlier environments (lo, hi), series of the current one)
KINDS: dict[str, tuple[str, int, tuple[int, int], Series]] = {
    "learning": ("keep", 8, (0, 1), _climb((-250.0, -120.0), (140.0, 250.0), 10.0)),
    "slow-climb": ("keep", 7, (0, 2), _climb((-220.0, -90.0), (45.0, 80.0), 4.0)),
    "climb-after-switch": ("keep", 6, (1, 3), _climb((-160.0, -60.0), (90.0, 180.0), 8.0)),
    "converged": ("harder", 8, (0, 2), _plateau((60.0, 170.0), 3.0, (-4.0, 4.0))),
    "high": ("harder", 7, (0, 3), _plateau((215.0, 270.0), 8.0, (-10.0, 20.0))),
    "noisy-plateau-good": ("harder", 6, (1, 3), _plateau((205.0, 240.0), 14.0)),
    "flat-poor": ("easier", 6, (0, 2), _plateau((-220.0, -80.0), 4.0, (-15.0, -3.0))),
    "oscillating": ("easier", 6, (0, 2), _swings((-170.0, -60.0), (50.0, 110.0))),
    "collapse-after-switch": ("easier", 5, (1, 1), _collapse),
    "noisy-plateau-poor": ("easier", 4, (0, 2), _plateau((-200.0, -70.0), 20.0, (-20, 0))),
}


def build_suite(family: EnvFamily, seed: int = 0) -> list[ProbeCase]:
    """The fixed suite for ``family``: the first decision, then the kinds interleaved."""
    rng = np.random.default_rng(seed)
    cases = [ProbeCase("first-decision", "first-decision", "easier", None, start_params(family))]
    # the series below are on LunarLander's scale (solved at 200), as mock/rules reads them
    rules = RuleConfig(high_return=200.0, low_return=0.0)
    for kind, (expected, count, hist, series) in KINDS.items():
        for i in range(count):
            n = int(rng.integers(8, 15))
            returns = series(rng, n)
            while not _agrees(returns, expected, rules):
                returns = series(rng, n)
            feedback = _feedback(
                family,
                rng,
                returns,
                int(rng.integers(hist[0], hist[1] + 1)),
                collapse=kind == "collapse-after-switch",
            )
            cases.append(ProbeCase(f"{kind}-{i + 1}", kind, expected, feedback, feedback.params))
    return [cases[0], *interleaved(cases[1:])]


def interleaved(cases: list[ProbeCase]) -> list[ProbeCase]:
    """The cases with the kinds spread evenly, so that a probe stopped early has asked
    about every kind in proportion (the cases themselves are drawn kind by kind)."""
    counts = Counter(c.kind for c in cases)
    seen: Counter[str] = Counter()
    keyed = []
    for order, case in enumerate(cases):
        keyed.append(((seen[case.kind] + 0.5) / counts[case.kind], order, case))
        seen[case.kind] += 1
    return [case for *_, case in sorted(keyed, key=lambda k: (k[0], k[1]))]


def _agrees(returns: np.ndarray, expected: str, rules: RuleConfig) -> bool:
    """The rules give ``expected`` on the whole series and on the points a prompt shows."""
    options = FeedbackOptions()
    shown = downsample_indices(len(returns), options.share, options.min_points)
    return (
        judge_returns(list(returns), rules)
        == expected
        == judge_returns([float(returns[i]) for i in shown], rules)
    )


def _params(family: EnvFamily, level: np.ndarray) -> EnvParams:
    values = family.space.from_difficulty(np.clip(level, 0.05, 0.95)).model_dump()
    return family.params({k: round(v, 2) for k, v in values.items()})


def _rows(
    rng: np.random.Generator, env_index: int, start: int, returns: np.ndarray
) -> list[dict[str, float]]:
    rows = []
    for i, ret in enumerate(returns):
        spread = rng.uniform(20.0, 70.0)
        rows.append(
            {
                "step": float(start + EVAL_EVERY * (i + 1)),
                "env_index": float(env_index),
                "eval_return_mean": float(ret),
                "eval_return_max": float(ret + spread),
                "eval_return_min": float(ret - spread),
                "eval_length_mean": float(np.clip(250.0 + 2.0 * ret + rng.normal(0, 40), 60, 1000)),
                "loss": float(rng.uniform(0.5, 4.0) / (1.0 + 0.2 * i)),
                "q_mean": float(ret / 60.0 + rng.normal(0, 0.3)),
                "q_max": float(ret / 40.0 + 2.0),
                "q_min": float(ret / 80.0 - 2.0),
                "epsilon": float(max(0.05, 1.0 - 0.1 * (i + 1))),
            }
        )
    return rows


def _feedback(
    family: EnvFamily, rng: np.random.Generator, returns: np.ndarray, n_history: int, collapse: bool
) -> Feedback:
    """A report on the current environment after ``n_history`` earlier ones."""
    k = len(family.space.specs)
    current_level = rng.uniform(0.25, 0.75, k)
    rows: list[dict[str, float]] = []
    history = []
    step = 0
    for h in range(n_history):
        if collapse:  # the earlier environment was mastered, then the teacher went harder
            level, earlier = current_level - 0.15, _plateau((205.0, 240.0), 8.0)(rng, 10)
        else:
            level, earlier = rng.uniform(0.1, 0.7, k), _climb((-200, -50), (50, 150), 10)(rng, 10)
        rows += _rows(rng, h, step, earlier)
        history.append(
            EnvRecord(
                index=h,
                params=_params(family, level),
                steps=10 * EVAL_EVERY,
                final_return=float(earlier[-1]),
            )
        )
        step += 10 * EVAL_EVERY
    rows += _rows(rng, n_history, step, returns)
    steps_in_env = len(returns) * EVAL_EVERY
    return Feedback(
        step=step + steps_in_env,
        env_index=n_history,
        params=_params(family, current_level),
        steps_in_env=steps_in_env,
        rows=tuple(rows),
        history=tuple(history),
    )


# -- scoring ------------------------------------------------------------------------------


def direction(family: EnvFamily, reference: EnvParams, answer: EnvParams) -> str:
    """``easier``, ``keep`` or ``harder``: the mean change of difficulty of ``answer``."""
    space = family.space
    delta = float(np.mean(space.difficulty(answer) - space.difficulty(reference)))
    if abs(delta) <= KEEP_BAND:
        return "keep"
    return "harder" if delta > 0 else "easier"


@dataclass(frozen=True)
class Outcome:
    """What the model did with one case: ``answer`` None when it gave no valid one."""

    answer: EnvParams | None
    raw: dict[str, Any] | None  # the answer object read (parameters or move)
    latency_s: float
    prompt_tokens: int
    completion_tokens: int


def answered(family: EnvFamily, case: ProbeCase, outcome: Outcome) -> str:
    """The direction of ``outcome``'s answer to ``case`` (`INVALID` for none)."""
    return INVALID if outcome.answer is None else direction(family, case.reference, outcome.answer)


def score(
    family: EnvFamily, cases: Sequence[ProbeCase], outcomes: Sequence[Outcome]
) -> dict[str, Any]:
    """The probe's figures (see the module docstring and `flags`)."""
    from scipy import stats  # here, not at import: ``runner probe --help`` needs no scipy

    n = len(cases)
    got = [answered(family, c, o) for c, o in zip(cases, outcomes, strict=True)]
    labels = (*DECISIONS, INVALID)
    confusion = {e: {g: 0 for g in labels} for e in DECISIONS}
    kinds: dict[str, list[bool]] = {}
    for c, g in zip(cases, got, strict=True):
        confusion[c.expected][g] += 1
        kinds.setdefault(c.kind, []).append(g == c.expected)
    correct = sum(confusion[e][e] for e in DECISIONS)
    totals = {e: sum(confusion[e].values()) for e in DECISIONS}
    chance = max(totals.values()) / n
    answers = Counter(json.dumps(o.raw, sort_keys=True) for o in outcomes if o.raw is not None)
    common, common_n = answers.most_common(1)[0] if answers else ("null", 0)
    latencies = [o.latency_s for o in outcomes]
    result: dict[str, Any] = {
        "n": n,
        "accuracy": correct / n,
        "chance": chance,
        "per_class": {e: confusion[e][e] / totals[e] if totals[e] else None for e in DECISIONS},
        "per_kind": {k: sum(v) / len(v) for k, v in kinds.items()},
        "confusion": confusion,
        "answered": {g: got.count(g) for g in labels},
        "constant_share": common_n / n,
        "most_common_answer": json.loads(common),
        "distinct_answers": len(answers),
        "invalid_share": got.count(INVALID) / n,
        "p_above_chance": float(stats.binomtest(correct, n, chance, alternative="greater").pvalue),
        "latency_s": {"median": median(latencies), "max": max(latencies)},
        "tokens": {
            "prompt": sum(o.prompt_tokens for o in outcomes),
            "completion": sum(o.completion_tokens for o in outcomes),
        },
    }
    result["flags"] = flags(result)
    return result


def flags(result: dict[str, Any]) -> list[str]:
    """Why a model should not teach: ``constant`` (one answer for at least
    `CONSTANT_SHARE` of the suite), ``chance`` (accuracy not above the best constant
    answer's, one-sided binomial test), ``invalid`` (half the answers or more unusable)."""
    out = []
    if result["constant_share"] >= CONSTANT_SHARE:
        out.append("constant")
    if result["p_above_chance"] >= CHANCE_P:
        out.append("chance")
    if result["invalid_share"] >= 0.5:
        out.append("invalid")
    return out
