"""``transcript.jsonl``: the append-only record of an LLM teacher's exchanges.

One JSON object per line, each with a ``type``:

* ``header`` (first line): model, settings, the prompt templates used, the family.
* ``exchange``: one call, keyed by ``call`` (0, 1, 2... over the run): the ``decision``
  it belongs to, ``attempt`` (0 = first request, then repairs), the ``messages`` sent,
  the ``raw`` answer, ``outcome`` (``ok``, ``invalid`` or ``call_error``), the parsed
  ``params`` or the ``error``, tokens, cost, latency, retries, model, and ``failures``:
  one line per failed attempt of the call (timeouts, rate limits... retried or not).
* ``decision``: what the teacher answered at decision ``decision``: ``params``,
  ``source`` (``llm`` or ``fallback``), the ``calls`` it took.

Lines are written as they happen (a crash loses nothing before it). A resumed run
reopens the file with ``reuse=True``: the records are read back (a line cut short by a
kill is dropped) and new ones appended after them. Every string written passes
`redact`, which blanks the values of secret-looking environment variables and anything
shaped like an API key.
"""

from __future__ import annotations

import json
import logging
import os
import re
from collections.abc import Callable
from pathlib import Path
from typing import Any

from ..base import TeacherError
from .urls import redact_urls

log = logging.getLogger(__name__)

FILENAME = "transcript.jsonl"
_SECRET_NAME = re.compile(r"(KEY|TOKEN|SECRET|PASSWORD|PASSWD|CREDENTIALS?)$", re.IGNORECASE)
_KEY_SHAPE = re.compile(r"\b(?:sk|rk|pk|gsk|xai)-[A-Za-z0-9_\-]{16,}|\bhf_[A-Za-z0-9]{20,}")


def redact(text: str) -> str:
    """``text`` with secret environment values and key-shaped tokens replaced."""
    for name, value in os.environ.items():
        if len(value) >= 8 and _SECRET_NAME.search(name) and value in text:
            text = text.replace(value, f"[{name} redacted]")
    return redact_urls(_KEY_SHAPE.sub("[key redacted]", text))


def redacted(data: Any) -> Any:
    """``data`` (JSON-like) with `redact` applied to every string in it."""
    if isinstance(data, str):
        return redact(data)
    if isinstance(data, dict):
        return {k: redacted(v) for k, v in data.items()}
    if isinstance(data, list | tuple):
        return [redacted(v) for v in data]
    return data


class Transcript:
    """Records in memory, and appended to ``path`` line by line when a path is given.

    A new transcript starts an empty file; with ``reuse`` an existing file is read back
    and appended to (see `read_back`).
    """

    def __init__(self, path: Path | None = None, *, reuse: bool = False) -> None:
        self.path = path
        self.records: list[dict[str, Any]] = []
        if path is None:
            return
        path.parent.mkdir(parents=True, exist_ok=True)
        if reuse and path.exists():
            self.records = read_back(path)
        else:
            path.write_text("")

    def keep(self, wanted: Callable[[dict[str, Any]], bool]) -> None:
        """Drop the records ``wanted`` refuses, from memory and (atomically) the file."""
        self.records = [r for r in self.records if wanted(r)]
        if self.path is not None:
            tmp = self.path.with_name(f".{self.path.name}.tmp")
            tmp.write_text(
                "".join(json.dumps(r, allow_nan=False) + "\n" for r in self.records),
                encoding="utf-8",
            )
            os.replace(tmp, self.path)

    def append(self, record: dict[str, Any]) -> dict[str, Any]:
        record = redacted(record)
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


def read_back(path: Path) -> list[dict[str, Any]]:
    """The records of a transcript a killed run left; a last line cut short by the kill
    (or anything after the first unreadable line) is dropped from the file too."""
    data = path.read_bytes()
    records: list[dict[str, Any]] = []
    good = 0
    for line in data.splitlines(keepends=True):
        try:
            record = json.loads(line)
        except ValueError:
            break
        if not line.endswith(b"\n") or not isinstance(record, dict) or "type" not in record:
            break
        records.append(record)
        good += len(line)
    if good < len(data):
        log.warning("%s: dropping %d bytes after its last complete record", path, len(data) - good)
        with path.open("r+b") as fh:
            fh.truncate(good)
    return records


def read_transcript(path: Path) -> list[dict[str, Any]]:
    """The records of a transcript file; a missing or malformed one raises TeacherError."""
    try:
        lines = Path(path).read_text(encoding="utf-8").splitlines()
    except (OSError, ValueError) as exc:
        raise TeacherError(f"cannot read transcript {path}: {exc}") from exc
    records = []
    for n, line in enumerate(lines, 1):
        if not line.strip():
            continue
        try:
            records.append(json.loads(line))
        except ValueError as exc:
            raise TeacherError(f"transcript {path}: line {n} is not valid JSON ({exc})") from None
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
    failures: dict[str, int] = {}
    for e in exchanges:
        for line in e.get("failures", ()):
            kind = line.partition(":")[0]
            failures[kind] = failures.get(kind, 0) + 1
    return {
        "llm_model": header.get("model"),
        "llm_label": header.get("label") or header.get("model"),
        "llm_calls": len(exchanges),
        "llm_decisions": len(decisions),
        "llm_fallbacks": sum(d["source"] == "fallback" for d in decisions),
        "llm_invalid_answers": sum(e["outcome"] == "invalid" for e in exchanges),
        "llm_repairs": sum(e["attempt"] > 0 for e in exchanges),
        "llm_call_errors": sum(e["outcome"] == "call_error" for e in exchanges),
        "llm_retries": sum(e["retries"] for e in exchanges),
        "llm_failed_attempts": dict(sorted(failures.items())),
        "prompt_tokens": prompt,
        "completion_tokens": completion,
        "total_tokens": prompt + completion,
        "cost_usd": sum(e["cost_usd"] for e in exchanges),
        "calls": [
            {
                k: e[k]
                for k in (
                    "call",
                    "decision",
                    "attempt",
                    "outcome",
                    "prompt_tokens",
                    "completion_tokens",
                    "cost_usd",
                    "latency_s",
                    "retries",
                )
            }
            for e in exchanges
        ],
    }
