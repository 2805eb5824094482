"""One call path to any LLM: ``LLMClient.complete(messages) -> Completion``.

The client is built for one model and one answer schema (the JSON schema of the env
family's parameters, used for the response format).

litellm is imported lazily, here only, with ``LITELLM_LOCAL_MODEL_COST_MAP=True`` set
first (unless the environment already says otherwise) so that importing it fetches
nothing: no network traffic happens unless a remote model is called. The offline mock
provider (``mock/...`` models) is registered at the same time.

Transport errors (timeouts, rate limits, 5xx answers, refused or dropped connections,
responses without an answer in them) are retried with tenacity a bounded number of
times, with the backoff of `failures.BackoffWait`; other errors (authentication, bad
request...) are not retried; those no retry can fix carry their cause
(`failures.refusal`) and the provider's message. Either way a call that cannot be completed raises
`LLMCallError`; the caller decides what to do. Every failed attempt is described in
``failures`` (of the `Completion` or the `LLMCallError`), so the transcript holds each.

API keys are never handled here: litellm reads them from the provider's environment
variable, or ``api_key_env`` names the variable to read at call time.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import math
import os
import time
from collections.abc import Callable
from dataclasses import dataclass
from types import ModuleType
from typing import Any
from urllib.parse import urlsplit

import numpy as np
import tenacity

from ..base import TeacherError
from .config import ClientSettings
from .failures import (
    BackoffWait,
    BadResponse,
    EndpointRefused,
    LLMCallError,
    ModelUnreachable,
    describe_failure,
    is_transient,
    no_answer,
    provider_message,
    refusal,
    retry_after,
)
from .transcript import redact
from .urls import redact_urls

__all__ = [
    "BackoffWait",
    "ClientSettings",
    "Completion",
    "EndpointRefused",
    "LLMCallError",
    "LLMClient",
    "ModelUnreachable",
    "is_mock",
    "is_transient",
    "load_litellm",
    "redact_url",
    "retry_after",
]

log = logging.getLogger(__name__)

MOCK_PREFIX = "mock/"
#: Sent as the key to an OpenAI-compatible server at ``api_base`` when no key is set:
#: local servers ignore it, and the OpenAI client refuses to run without one.
NO_KEY = "no-key"
#: Where litellm sends a provider's requests when no api_base is given (local servers).
DEFAULT_BASES = {"ollama": "http://localhost:11434", "ollama_chat": "http://localhost:11434"}


def load_litellm() -> ModuleType:
    """litellm, imported offline on first use, with the ``mock`` provider registered."""
    os.environ.setdefault("LITELLM_LOCAL_MODEL_COST_MAP", "True")
    import litellm

    litellm.suppress_debug_info = True  # it would print banners on stdout
    if not os.environ.get("LITELLM_LOG"):  # its INFO lines would flood the run's log
        for name in ("LiteLLM", "LiteLLM Router", "LiteLLM Proxy"):
            logging.getLogger(name).setLevel(logging.WARNING)
    # httpx logs an INFO line per request, one per LLM call: litellm 1.111 quiets it, not
    # every release does (a fresh install resolves another); a level set by the user is kept
    http = logging.getLogger("httpx")
    if http.level == logging.NOTSET:
        http.setLevel(logging.WARNING)
    from .mock import register

    register(litellm)
    return litellm


@dataclass(frozen=True)
class Completion:
    """What one call returned."""

    text: str
    prompt_tokens: int
    completion_tokens: int
    cost_usd: float
    priced: bool
    latency_s: float
    retries: int
    #: The model name the server answered with (its own report of who completed).
    response_model: str | None = None
    #: One line per failed attempt before the answer came (see `describe_failure`).
    failures: tuple[str, ...] = ()


def is_mock(model: str) -> bool:
    return model.startswith(MOCK_PREFIX)


def redact_url(url: str | None) -> str | None:
    """``url`` without user name, password or secret query values (safe to record)."""
    return None if url is None else redact_urls(url)


#: litellm providers of self-hosted servers that constrain an answer to a JSON schema
#: (Ollama's ``format``, vLLM's guided decoding), which litellm passes on when it lists
#: ``response_format`` for the provider; its per-model table does not know their models.
SCHEMA_SERVERS = ("ollama", "ollama_chat", "hosted_vllm")


def has_enum(schema: dict[str, Any]) -> bool:
    """True when a property of the answer schema is an enum (the moves mode's)."""
    return any("enum" in p for p in schema.get("properties", {}).values())


class LLMClient:
    """Calls one model through ``litellm.completion``; see the module docstring."""

    def __init__(
        self,
        settings: ClientSettings,
        rng: np.random.Generator,
        schema: dict[str, Any] | None = None,
        sleep: Callable[[float], None] = time.sleep,
    ) -> None:
        self.settings = settings
        self.rng = rng
        self.schema = schema or {"type": "object"}
        self.sleep = sleep
        self.litellm = load_litellm()
        self.check_model()
        self.format_kind = self._format_kind()

    # -- set-up ---------------------------------------------------------------------------
    def check_model(self) -> None:
        """Raise `TeacherError` for a model string litellm cannot route."""
        s = self.settings
        if is_mock(s.model):
            from .mock import parse_model

            try:
                parse_model(s.model)
            except ValueError as exc:
                raise TeacherError(f"model {s.model!r}: {exc}") from None
            return
        try:
            self.litellm.get_llm_provider(s.model, api_base=s.api_base)
        except self.litellm.exceptions.BadRequestError:
            raise TeacherError(
                f"model {s.model!r} names no provider litellm knows; use e.g. "
                "'openai/NAME' (with --api-base for any OpenAI-compatible server), "
                "'ollama_chat/NAME', 'hosted_vllm/NAME', a hosted model like 'gpt-4o-mini', "
                "or a mock like 'mock/rules'"
            ) from None
        if s.api_key_env is not None and not os.environ.get(s.api_key_env):
            raise TeacherError(f"api_key_env {s.api_key_env!r} is not set in the environment")

    def check_key(self) -> None:
        """Raise `TeacherError` when the model is a hosted one whose API key litellm
        cannot find: every call would fail, and the run train on fallbacks only.

        Checked only where a key is all it takes (the variables litellm names all end
        in ``_API_KEY``; not for ``api_base`` servers, mocks, or ``api_key_env``)."""
        s = self.settings
        if is_mock(s.model) or s.api_base is not None or s.api_key_env is not None:
            return
        found = self.litellm.validate_environment(model=s.model)
        missing = list(found.get("missing_keys") or [])
        if (
            found.get("keys_in_environment")
            or not missing
            or not all(k.endswith("_API_KEY") for k in missing)
        ):
            return
        raise TeacherError(
            f"model {s.model!r} needs {' or '.join(missing)} set in the environment "
            "(or --teacher-option api_key_env=NAME naming the variable that holds the key)"
        )

    def _format_kind(self) -> str:
        """``auto``: a JSON schema where litellm says the model supports one; an answer
        with an enum (the moves mode) also on a self-hosted server (`SCHEMA_SERVERS`)
        whose provider litellm gives ``response_format``; else JSON mode where supported,
        else none. An enum sent without its schema is noted (it is checked after)."""
        s = self.settings
        if s.response_format != "auto":
            return s.response_format
        lm = self.litellm
        provider = lm.get_llm_provider(s.model)[1]
        if lm.supports_response_schema(model=s.model, custom_llm_provider=provider):
            return "json_schema"
        supported = lm.get_supported_openai_params(model=s.model, custom_llm_provider=provider)
        takes_format = bool(supported and "response_format" in supported)
        if has_enum(self.schema):
            if takes_format and provider in SCHEMA_SERVERS:
                return "json_schema"  # litellm hands it on (Ollama: as its format)
            log.info(
                "%s: litellm knows no JSON schema support for this model, so the answer's "
                "enum is not enforced by the server (answers are checked after; "
                "--response-format json_schema sends it anyway, json_object_schema in "
                "llama.cpp's form)",
                s.model,
            )
        return "json_object" if takes_format else "none"

    def response_format(self) -> dict[str, Any] | None:
        """The ``response_format`` argument for this model and answer schema."""
        kind, schema = self.format_kind, self.schema
        if kind == "json_schema":
            return {
                "type": "json_schema",
                "json_schema": {"name": "environment_parameters", "schema": schema, "strict": True},
            }
        if kind == "json_object_schema":  # llama.cpp's server reads the schema here
            return {"type": "json_object", "schema": schema}
        if kind == "json_object":
            return {"type": "json_object"}
        return None

    def count_tokens(self, messages: list[dict[str, str]]) -> int:
        """Tokens of ``messages`` for this model, by litellm's token counter."""
        return int(self.litellm.token_counter(model=self.settings.model, messages=messages))

    # -- the call -------------------------------------------------------------------------
    def complete(self, messages: list[dict[str, str]]) -> Completion:
        """The model's answer to ``messages``; raises `LLMCallError` when it cannot be had."""
        kwargs = self._kwargs(messages)
        failures: list[str] = []
        errors: list[BaseException] = []

        def before_sleep(state: tenacity.RetryCallState) -> None:
            exc = state.outcome.exception() if state.outcome else None
            if exc is not None:
                errors.append(exc)
                failures.append(describe_failure(exc))
            self._log_retry(state)

        retrying = tenacity.Retrying(
            stop=tenacity.stop_after_attempt(1 + self.settings.retry_attempts),
            wait=BackoffWait(self.settings, self.rng),
            retry=tenacity.retry_if_exception(is_transient),
            sleep=self.sleep,
            before_sleep=before_sleep,
            reraise=True,
        )
        tries = 0
        import openai

        try:
            for attempt in retrying:
                with attempt:
                    tries = attempt.retry_state.attempt_number
                    if is_mock(self.settings.model):
                        kwargs["metadata"] = {"retry": tries - 1}
                    started = time.perf_counter()
                    response = self.litellm.completion(**kwargs)
                    latency = time.perf_counter() - started
                    done = self._completion(response, messages, latency, tries - 1)
        except (openai.OpenAIError, BadResponse) as exc:
            raise LLMCallError(
                redact(f"{type(exc).__name__}: {exc}"),
                retries=max(tries - 1, 0),
                transient=is_transient(exc),
                failures=(*failures, describe_failure(exc)),
                unreachable=all(map(no_answer, (*errors, exc))),
                refusal=refusal(exc),
                status=getattr(exc, "status_code", None),
                provider_message=provider_message(exc),
            ) from exc
        return dataclasses.replace(done, failures=tuple(failures))

    def endpoint(self) -> str:
        """``host:port`` the model is reached at (credentials never shown)."""
        s = self.settings
        base = s.api_base or DEFAULT_BASES.get(s.model.partition("/")[0])
        if base is None:
            return "the provider's default endpoint"
        parts = urlsplit(base)
        port = parts.port or {"http": 80, "https": 443}.get(parts.scheme)
        return f"{parts.hostname}:{port}" if port else str(parts.hostname)

    def _kwargs(self, messages: list[dict[str, str]]) -> dict[str, Any]:
        s = self.settings
        kwargs: dict[str, Any] = {
            "model": s.model,
            "messages": messages,
            "timeout": s.timeout,
            "num_retries": 0,
        }
        for key in ("temperature", "max_tokens", "seed", "api_base"):
            value = getattr(s, key)
            if value is not None:
                kwargs[key] = value
        fmt = self.response_format()
        if fmt is not None:
            kwargs["response_format"] = fmt
        if s.api_key_env is not None:
            kwargs["api_key"] = os.environ.get(s.api_key_env)
        elif s.api_base and s.model.startswith("openai/") and not os.environ.get("OPENAI_API_KEY"):
            kwargs["api_key"] = NO_KEY
        return kwargs

    def _completion(
        self, response: Any, messages: list[dict[str, str]], latency: float, retries: int
    ) -> Completion:
        lm = self.litellm
        text = answer_text(response)
        usage = getattr(response, "usage", None)
        prompt = count(getattr(usage, "prompt_tokens", 0)) or self.count_tokens(messages)
        completion = count(getattr(usage, "completion_tokens", 0))
        if not completion and text:
            completion = int(lm.token_counter(model=self.settings.model, text=text))
        try:
            cost = float(
                lm.completion_cost(completion_response=response, model=self.settings.model)
            )
            priced = True
        except lm.exceptions.ModelNotMappedError:
            log.debug("no price known for %s; its calls count 0", self.settings.model)
            cost, priced = 0.0, False
        return Completion(
            text=text,
            prompt_tokens=prompt,
            completion_tokens=completion,
            cost_usd=cost,
            priced=priced,
            latency_s=latency,
            retries=retries,
            response_model=getattr(response, "model", None),
        )

    def _log_retry(self, state: tenacity.RetryCallState) -> None:
        exc = state.outcome.exception() if state.outcome else None
        wait = state.next_action.sleep if state.next_action else 0.0
        log.warning(
            "LLM call to %s failed (%s); retry %d/%d in %.2f s",
            self.settings.label or self.settings.model,
            type(exc).__name__,
            state.attempt_number,
            self.settings.retry_attempts,
            wait,
        )


def answer_text(response: Any) -> str:
    """The text of the response's first choice; `BadResponse` when it holds none.
    Content that is not a string (some servers send numbers or objects) becomes JSON."""
    choices = getattr(response, "choices", None)
    if not choices:
        raise BadResponse("the response holds no choices")
    message = getattr(choices[0], "message", None)
    if message is None:
        raise BadResponse("the response's first choice holds no message")
    content = getattr(message, "content", None)
    if content is None or isinstance(content, str):
        return content or ""
    return json.dumps(content, default=str)


def count(value: Any) -> int:
    """A token count from a usage field; 0 for anything that is not a count."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        return 0
    return int(value) if math.isfinite(value) and value > 0 else 0
