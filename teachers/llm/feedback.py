"""Policy feedback: the run's metrics rows turned into text an LLM can read.

The series of the current environment (evaluation return, episode length, critic loss,
Q values) are downsampled to a share of their points (10 % by default, never fewer than
``min_points``) and summarised by their mean, max and min over *all* points. Earlier
environments are listed with their parameters and how training went on each.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass

from acl_llm.envs import EnvParams

from ..base import Feedback

#: (column title, metrics-row key) of every series shown, in order.
SERIES: tuple[tuple[str, str], ...] = (
    ("eval return", "eval_return_mean"),
    ("episode length", "eval_length_mean"),
    ("critic loss", "loss"),
    ("Q mean", "q_mean"),
)


@dataclass(frozen=True)
class FeedbackOptions:
    """How much of the metrics to show.

    Attributes:
        share: share of the evaluation points of a series to keep (0 < share <= 1).
        min_points: keep at least this many points (or all, when there are fewer).
        max_points: keep at most this many (None: no cap); the token budget lowers it.
        max_history: earlier environments to list, the most recent ones (None: all).
    """

    share: float = 0.1
    min_points: int = 5
    max_points: int | None = None
    max_history: int | None = None


def downsample_indices(
    n: int, share: float, min_points: int, max_points: int | None = None
) -> list[int]:
    """Evenly spaced indices into ``n`` points, always holding the first and the last.

    ``ceil(share * n)`` points are kept, at least ``min_points`` and at most
    ``max_points`` (and never more than ``n``).
    """
    if n <= 0:
        return []
    k = max(math.ceil(share * n), min_points)
    if max_points is not None:
        k = min(k, max(max_points, 1))
    k = min(k, n)
    if k == 1:
        return [n - 1]
    return sorted({round(i * (n - 1) / (k - 1)) for i in range(k)})


def fmt(value: float | None) -> str:
    """A number as shown to the LLM: ``n/a`` for missing or non-finite values."""
    if value is None or not math.isfinite(value):
        return "n/a"
    if value == 0 or abs(value) >= 0.01:
        return f"{value:.2f}"
    return f"{value:.3g}"


def shown_number(value: float | None) -> float | None:
    """A number as the report shows it (`fmt`), as a number; None where it shows n/a."""
    text = fmt(value)
    return None if text == "n/a" else float(text)


def shown_rows(
    rows: Sequence[dict[str, float]], options: FeedbackOptions
) -> list[dict[str, float]]:
    """The rows the report's table shows: downsampled as ``options`` say."""
    keep = downsample_indices(len(rows), options.share, options.min_points, options.max_points)
    return [rows[i] for i in keep]


def stats(values: Sequence[float]) -> tuple[float, float, float] | None:
    """(mean, max, min) of the finite values, or None when there are none."""
    finite = [v for v in values if v is not None and math.isfinite(v)]
    if not finite:
        return None
    return sum(finite) / len(finite), max(finite), min(finite)


#: Said before the metrics when the training loop reported no evaluation.
TRAINING_ROWS_NOTE = (
    "Note: the training loop reported no evaluation, so these points are training "
    "episodes, one per episode: their return was earned while exploring (not by the "
    "greedy policy), and critic loss and Q values are not available.\n\n"
)


def rows_note(feedback: Feedback) -> str:
    """`TRAINING_ROWS_NOTE` when the rows come from training episodes, else nothing."""
    return "" if feedback.rows_source == "evaluation" else TRAINING_ROWS_NOTE


def metrics_text(rows: Sequence[dict[str, float]], options: FeedbackOptions) -> str:
    """A markdown table of the downsampled series and a line of statistics per series."""
    if not rows:
        return "No evaluation point has been logged on this environment yet."
    shown = shown_rows(rows, options)
    header = "| step | " + " | ".join(title for title, _ in SERIES) + " |"
    lines = [
        f"{len(shown)} of {len(rows)} evaluation points shown:",
        "",
        header,
        "|" + "---:|" * (len(SERIES) + 1),
    ]
    for row in shown:
        cells = " | ".join(fmt(row.get(key)) for _, key in SERIES)
        lines.append(f"| {int(row['step'])} | {cells} |")
    lines += ["", f"Over all {len(rows)} points:"]
    for title, key in SERIES:
        s = stats([r.get(key, math.nan) for r in rows])
        lines.append(
            f"- {title}: no value yet"
            if s is None
            else f"- {title}: mean {fmt(s[0])}, max {fmt(s[1])}, min {fmt(s[2])}"
        )
    return "\n".join(lines)


def params_text(params: EnvParams) -> str:
    """Parameters as exact JSON, so that an LLM can copy them back to keep them."""
    return json.dumps(params.as_dict())


def history_text(feedback: Feedback, options: FeedbackOptions) -> str:
    """One line per earlier environment: parameters, steps and its evaluation returns."""
    history = list(feedback.history)
    if not history:
        return "None: this is the first environment."
    shown = (
        history if options.max_history is None else history[len(history) - options.max_history :]
    )
    lines = []
    if len(shown) < len(history):
        lines.append(f"({len(history) - len(shown)} older environments left out)")
    for record in shown:
        returns = [
            r["eval_return_mean"] for r in feedback.rows if int(r["env_index"]) == record.index
        ]
        values = ", ".join(f"{k}={v:.4g}" for k, v in record.params.as_dict().items())
        s = stats(returns)
        how = (
            "no evaluation"
            if s is None
            else (
                f"eval return first {fmt(returns[0])}, last {fmt(returns[-1])}, "
                f"best {fmt(s[1])}, mean {fmt(s[0])}"
            )
        )
        lines.append(f"- environment {record.index + 1}: {values}; {record.steps} steps; {how}")
    return "\n".join(lines)
