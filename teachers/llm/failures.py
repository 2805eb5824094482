"""Failed calls: the errors a call ends with, which failures are worth another
attempt, and how long to wait before it (`BackoffWait`, for tenacity).

Transport errors (timeouts, rate limits, 5xx answers, refused or dropped connections,
responses without an answer in them) are retried: exponential backoff with full jitter
drawn from the client's own generator, at least as long as a ``Retry-After`` header
asks. Other errors (authentication, bad request...) are not.
"""

from __future__ import annotations

import email.utils
import time
from typing import Any

import numpy as np
import tenacity

from ..base import TeacherError
from .config import ClientSettings
from .transcript import redact


class LLMCallError(TeacherError):
    """A call failed for good (after retries, or at once for errors not worth retrying)."""

    def __init__(
        self,
        message: str,
        *,
        retries: int,
        transient: bool,
        failures: tuple[str, ...] = (),
        unreachable: bool = False,
    ) -> None:
        super().__init__(message)
        self.retries = retries
        self.transient = transient
        self.failures = failures
        #: Every attempt was a transport error (refused, DNS, timeout, 5xx): no answer came.
        self.unreachable = unreachable


class ModelUnreachable(RuntimeError):
    """The run's first decision could not reach the model at all: training would be
    the family's defaults only, so the run stops before it starts."""


class BadResponse(Exception):
    """A response that holds no answer (no choices, no message): retried like a 5xx."""


def describe_failure(exc: BaseException) -> str:
    """One redacted line naming a failed attempt: ``Kind: first line of the message``."""
    first = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
    return redact(f"{type(exc).__name__}: {first[:300]}")


def is_transient(exc: BaseException) -> bool:
    """Worth retrying: timeouts, rate limits, refused or broken connections, 5xx,
    responses without an answer."""
    import openai

    if isinstance(exc, BadResponse):
        return True
    if isinstance(exc, openai.APITimeoutError | openai.APIConnectionError | openai.RateLimitError):
        return True
    status = getattr(exc, "status_code", None)
    return isinstance(exc, openai.APIStatusError) and isinstance(status, int) and status >= 500


def no_answer(exc: BaseException) -> bool:
    """The server gave no answer at all: refused, DNS, timeout, dropped, 5xx."""
    import openai

    status = getattr(exc, "status_code", None)
    return isinstance(exc, openai.APIConnectionError) or (
        isinstance(exc, openai.APIStatusError) and isinstance(status, int) and status >= 500
    )


def retry_after(exc: BaseException) -> float | None:
    """Seconds a ``Retry-After`` (or ``retry-after-ms``) header of the error asks to wait."""
    headers: Any = getattr(getattr(exc, "response", None), "headers", None) or getattr(
        exc, "headers", None
    )
    if not headers:
        return None
    millis = headers.get("retry-after-ms")
    if millis is not None:
        try:
            return max(float(millis) / 1000.0, 0.0)
        except ValueError:
            pass
    value = headers.get("retry-after")
    if value is None:
        return None
    try:
        return max(float(value), 0.0)
    except ValueError:
        when = email.utils.parsedate_to_datetime(value) if value.strip() else None
        return None if when is None else max(when.timestamp() - time.time(), 0.0)


class BackoffWait:
    """tenacity wait: full-jitter exponential backoff, never shorter than Retry-After."""

    def __init__(self, settings: ClientSettings, rng: np.random.Generator) -> None:
        self.settings = settings
        self.rng = rng

    def __call__(self, state: tenacity.RetryCallState) -> float:
        s = self.settings
        ceiling = min(s.backoff_max, s.backoff_base * 2 ** (state.attempt_number - 1))
        wait = float(self.rng.uniform(0.0, ceiling)) if ceiling > 0 else 0.0
        exc = state.outcome.exception() if state.outcome else None
        asked = retry_after(exc) if exc is not None else None
        if asked is not None:
            wait = max(wait, min(asked, s.retry_after_max))
        return wait
