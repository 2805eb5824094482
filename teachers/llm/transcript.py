"""``transcript.jsonl``: the append-only record of an LLM teacher's exchanges.

One JSON object per line, each with a ``type``:

* ``header`` (first line): model, settings, the prompt templates used, the family.
* ``exchange``: one call, keyed by ``call`` (0, 1, 2... over the run): the ``decision``
  it belongs to, ``attempt`` (0 = first request, then repairs), the ``messages`` sent,
  the ``raw`` answer, ``outcome`` (``ok``, ``invalid`` or ``call_error``), the parsed
  ``params`` or the ``error``, tokens, cost, latency, retries, model.
* ``decision``: what the teacher answered at decision ``decision``: ``params``,
  ``source`` (``llm`` or ``fallback``), the ``calls`` it took.

Lines are written as they happen (a crash loses nothing before it). Every string
written passes `redact`, which blanks the values of secret-looking environment
variables and anything shaped like an API key.
"""

from __future__ import annotations

import json
import os
import re
from pathlib import Path
from typing import Any

from ..base import TeacherError

FILENAME = "transcript.jsonl"
_SECRET_NAME = re.compile(r"(KEY|TOKEN|SECRET|PASSWORD|PASSWD|CREDENTIALS?)$", re.IGNORECASE)
_KEY_SHAPE = re.compile(r"\b(?:sk|rk|pk|gsk|xai)-[A-Za-z0-9_\-]{16,}|\bhf_[A-Za-z0-9]{20,}")


def redact(text: str) -> str:
    """``text`` with secret environment values and key-shaped tokens replaced."""
    for name, value in os.environ.items():
        if len(value) >= 8 and _SECRET_NAME.search(name) and value in text:
            text = text.replace(value, f"[{name} redacted]")
    return _KEY_SHAPE.sub("[key redacted]", text)


def _redacted(data: Any) -> Any:
    if isinstance(data, str):
        return redact(data)
    if isinstance(data, dict):
        return {k: _redacted(v) for k, v in data.items()}
    if isinstance(data, list | tuple):
        return [_redacted(v) for v in data]
    return data


class Transcript:
    """Records in memory, and appended to ``path`` line by line when a path is given."""

    def __init__(self, path: Path | None = None) -> None:
        self.path = path
        self.records: list[dict[str, Any]] = []
        if path is not None:
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text("")

    def append(self, record: dict[str, Any]) -> dict[str, Any]:
        record = _redacted(record)
        self.records.append(record)
        if self.path is not None:
            with self.path.open("a", encoding="utf-8") as fh:
                fh.write(json.dumps(record, allow_nan=False) + "\n")
        return record

    @property
    def exchanges(self) -> list[dict[str, Any]]:
        return [r for r in self.records if r["type"] == "exchange"]

    @property
    def decisions(self) -> list[dict[str, Any]]:
        return [r for r in self.records if r["type"] == "decision"]


def read_transcript(path: Path) -> list[dict[str, Any]]:
    """The records of a transcript file; a missing or malformed one raises TeacherError."""
    try:
        lines = Path(path).read_text(encoding="utf-8").splitlines()
        records = [json.loads(line) for line in lines if line.strip()]
    except (OSError, ValueError) as exc:
        raise TeacherError(f"cannot read transcript {path}: {exc}") from exc
    if not records or records[0].get("type") != "header":
        raise TeacherError(f"{path} is not an LLM transcript (no header line)")
    return records


def summarize(records: list[dict[str, Any]]) -> dict[str, Any]:
    """Calls, tokens and cost in total and per call: the teacher's part of summary.json."""
    exchanges = [r for r in records if r["type"] == "exchange"]
    decisions = [r for r in records if r["type"] == "decision"]
    header = next((r for r in records if r["type"] == "header"), {})
    prompt = sum(e["prompt_tokens"] for e in exchanges)
    completion = sum(e["completion_tokens"] for e in exchanges)
    return {
        "llm_model": header.get("model"),
        "llm_calls": len(exchanges),
        "llm_decisions": len(decisions),
        "llm_fallbacks": sum(d["source"] == "fallback" for d in decisions),
        "llm_invalid_answers": sum(e["outcome"] == "invalid" for e in exchanges),
        "llm_call_errors": sum(e["outcome"] == "call_error" for e in exchanges),
        "llm_retries": sum(e["retries"] for e in exchanges),
        "prompt_tokens": prompt,
        "completion_tokens": completion,
        "total_tokens": prompt + completion,
        "cost_usd": sum(e["cost_usd"] for e in exchanges),
        "calls": [
            {k: e[k] for k in ("call", "decision", "attempt", "outcome", "prompt_tokens",
                               "completion_tokens", "cost_usd", "latency_s", "retries")}
            for e in exchanges
        ],
    }
