"""Failed calls: the errors a call ends with, which failures are worth another
attempt, and how long to wait before it (`BackoffWait`, for tenacity).

Transport errors (timeouts, rate limits, 5xx answers, refused or dropped connections,
responses without an answer in them) are retried: exponential backoff with full jitter
drawn from the client's own generator, at least as long as a ``Retry-After`` header
asks. Other errors (authentication, bad request...) are not; `refusal` names the ones
no retry can fix (authentication, model not found, bad request), which stop a run whose
model never answered (`EndpointRefused`), with the provider's own message
(`provider_message`).
"""

from __future__ import annotations

import email.utils
import json
import re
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
        refusal: str | None = None,
        status: int | None = None,
        provider_message: str = "",
    ) -> None:
        super().__init__(message)
        self.retries = retries
        self.transient = transient
        self.failures = failures
        #: Every attempt was a transport error (refused, DNS, timeout, 5xx): no answer came.
        self.unreachable = unreachable
        #: What the endpoint refused, when no retry can fix it (`refusal`), else None.
        self.refusal = refusal
        #: The HTTP status of the last attempt's error, when it had one.
        self.status = status
        #: The provider's own message of the last attempt's error (`provider_message`).
        self.provider_message = provider_message


class RunCannotStart(RuntimeError):
    """The model failed before it ever answered, in a way every later call would repeat:
    training would be on fallback decisions only, so the run stops before it starts
    (the command leaves ``--out`` as it found it)."""


class ModelUnreachable(RunCannotStart):
    """The run's first decision could not reach the model at all: training would be
    the family's defaults only, so the run stops before it starts."""


class EndpointRefused(RunCannotStart):
    """The endpoint answered the first call with an error no retry can fix (wrong key,
    unknown model, bad request): the run stops before it starts, naming the cause."""


#: HTTP statuses of the errors no retry can fix, and what each says is wrong.
REFUSALS = {
    401: "authentication failed",
    403: "authentication failed (access denied)",
    404: "model not found",
    400: "request refused (bad request or unknown model)",
    422: "request refused (bad request or unknown model)",
}


def refusal(exc: BaseException) -> str | None:
    """What an error that no retry can fix says is wrong (`REFUSALS`), by litellm's
    exception class or the HTTP status; None for any other error."""
    import litellm

    status = getattr(exc, "status_code", None)
    if isinstance(status, int) and status in REFUSALS:
        return REFUSALS[status]
    if isinstance(exc, litellm.AuthenticationError):
        return REFUSALS[401]
    if isinstance(exc, litellm.PermissionDeniedError):
        return REFUSALS[403]
    if isinstance(exc, litellm.NotFoundError):
        return REFUSALS[404]
    if isinstance(exc, litellm.BadRequestError):
        return REFUSALS[400]
    return None


#: litellm's prefixes before the provider's text: "litellm.NotFoundError: NotFoundError:
#: OpenAIException - ".
_LITELLM_PREFIX = re.compile(r"^(?:litellm\.\w+: )?(?:\w+Error: )?(?:\w+Exception - )?")


def _message_in(text: str) -> str:
    """The message of an error body: JSON's ``error.message``, ``error`` (Ollama's
    text), ``message`` or ``detail``, else the text's first line."""
    text = text.strip()
    try:
        data = json.loads(text)
    except ValueError:
        data = None
    if isinstance(data, dict):
        error = data.get("error", data)
        for found in (
            error.get("message") if isinstance(error, dict) else error,
            data.get("message"),
            data.get("detail"),
        ):
            if isinstance(found, str) and found.strip():
                return found.strip()
    return text.splitlines()[0] if text else ""


#: What to check after a refusal, by its HTTP status.
HINTS = {
    401: "check the API key (its variable, or --teacher-option api_key_env=NAME)",
    403: "check the API key and its access to this model",
    404: "check --model (for Ollama: ollama pull NAME) and --api-base",
}


def refused_message(model: str, endpoint: str, exc: LLMCallError) -> str:
    """The line a run stopped by a refusal (``exc.refusal``) ends with: the cause, the
    provider's message and what to check."""
    hint = HINTS.get(exc.status or 0, "check --model, --api-base and the teacher options")
    status = f" (HTTP {exc.status})" if exc.status else ""
    return (
        f"model {model} at {endpoint}: {exc.refusal}{status}: {exc.provider_message}; no "
        "retry can fix this, so the run stopped at its first call, before any training. "
        f"{hint[0].upper()}{hint[1:]}"
    )


def provider_message(exc: BaseException) -> str:
    """The provider's own message in an error (from the response body, where litellm's
    text lost it, as for an Ollama ``{"error": "..."}``), redacted, one line."""
    response = getattr(exc, "response", None)
    try:
        body = str(getattr(response, "text", "") or "")
    except Exception:  # a response whose body was never read
        body = ""
    for text in (body, _LITELLM_PREFIX.sub("", str(exc).strip())):
        found = _message_in(text)
        if found and not re.fullmatch(r"Error code: \d+", found):
            return redact(" ".join(found.split())[:300])
    return redact(type(exc).__name__)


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
