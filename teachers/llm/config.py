"""The LLM teacher's settings: `ClientSettings`, those of one model's calls, and
`LLMConfig`, the teacher's, which extends them (each field and default written once).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Literal

from pydantic import ConfigDict, Field, field_validator, model_validator

from acl_llm.envs.settings import Settings

from ..base import TeacherConfig
from .moves import MOVES
from .prompts import MOVE_STEPS
from .urls import redact_urls

ResponseFormat = Literal["auto", "json_schema", "json_object_schema", "json_object", "none"]

#: Default token budget of one request's prompt (system + user messages), counted with
#: litellm's token counter for the model.
TOKEN_BUDGET = 3000


#: The model name the runner replaces by its own local server (see acl_llm.runner.local_llm).
LOCAL_MODEL = "local"
#: The settings of that server (`LLMConfig` fields that only model 'local' takes).
LOCAL_SETTINGS = ("gguf", "ctx", "gpu_layers", "chat_format", "server_threads")
#: The first four bytes of every GGUF file.
GGUF_MAGIC = b"GGUF"


class ClientSettings(Settings):
    """Settings of one model's calls (`LLMClient`); the teacher's `LLMConfig` holds them."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    model: str = Field(
        LOCAL_MODEL,
        description="any litellm model string, a mock/... model, "
        "or 'local': the embedded model the runner serves ([local] extra)",
    )
    api_base: str | None = Field(
        None,
        description="URL of the model's server: an OpenAI-compatible one (vLLM, llama.cpp, "
        "LM Studio) or Ollama's (default: the provider's own)",
    )
    api_key_env: str | None = Field(
        None,
        description="environment variable holding the API key (default: the "
        "provider's own, read by litellm)",
    )
    temperature: float | None = Field(
        0.2, ge=0, le=2, description="sampling temperature; null: the model's"
    )
    max_tokens: int | None = Field(512, ge=1, description="answer length cap; null: none")
    timeout: float = Field(60.0, gt=0, description="seconds per request")
    response_format: ResponseFormat = Field(
        "auto",
        description="auto: JSON schema where litellm says the model supports it, "
        "else JSON mode where supported, else none; json_object_schema is llama.cpp's form",
    )
    retry_attempts: int = Field(3, ge=0, description="retries after a transport error")
    backoff_base: float = Field(1.0, ge=0, description="first backoff ceiling, seconds")
    backoff_max: float = Field(30.0, ge=0, description="largest backoff ceiling, seconds")
    retry_after_max: float = Field(120.0, ge=0, description="cap on a Retry-After wait")
    seed: int | None = Field(None, description="seed sent to the model (mocks: drawn if unset)")
    label: str | None = Field(
        None,
        description="how messages, reports and figures name the model (default: the model "
        "string; model 'local': its file's, e.g. gemma-3-270m (local))",
    )

    @field_validator("api_base")
    @classmethod
    def _no_credentials(cls, value: str | None) -> str | None:
        if value is not None and redact_urls(value) != value:
            raise ValueError(
                "api_base must not hold credentials (user info, or a key or "
                "token in the query); keys come from the environment only"
            )
        return value


class LLMConfig(ClientSettings, TeacherConfig):
    """Settings of the LLM teacher (``--teacher-option KEY=VALUE`` or the CLI flags):
    those of its calls (`ClientSettings`) and its own."""

    repair_attempts: int = Field(2, ge=0, description="re-asks after an invalid answer")
    prompts: Path | None = Field(
        None, description="directory of the five prompt templates (default: the shipped prompts/)"
    )
    downsample: float = Field(0.1, gt=0, le=1, description="share of metric points shown")
    min_points: int = Field(5, ge=1, description="metric points shown at least")
    token_budget: int = Field(TOKEN_BUDGET, ge=64, description="prompt tokens per request")
    keep_tolerance: float = Field(
        1e-3,
        ge=0,
        lt=0.5,
        description="an answer this close to the current parameters "
        "(share of each range) counts as keeping them",
    )
    answer: Literal["params", "moves"] = Field(
        "params",
        description="params: the model writes every parameter (the paper's); "
        f"moves: it picks one of {', '.join(repr(m) for m in MOVES)} from an enum and the "
        "teacher moves along the difficulty axis",
    )
    move_small: float = Field(
        MOVE_STEPS[0], gt=0, le=1, description="moves: share of each range of a small step"
    )
    move_large: float = Field(
        MOVE_STEPS[1], gt=0, le=1, description="moves: share of each range of a large step"
    )
    gguf: Path | None = Field(
        None,
        description="model 'local': the GGUF file to serve (default: the shipped "
        "Gemma 3 270M Q4_K_M)",
    )
    ctx: int = Field(4096, ge=64, le=131_072, description="model 'local': context length in tokens")
    gpu_layers: int | None = Field(
        None,
        ge=-1,
        description="model 'local': layers offloaded to a GPU, -1 all (default: "
        "llama-cpp-python's, none on a CPU build)",
    )
    chat_format: str | None = Field(
        None,
        description="model 'local': llama-cpp-python chat format, e.g. gemma (default: "
        "the file's own chat template, else llama-cpp-python's guess, else llama-2)",
    )
    server_threads: int | None = Field(
        None,
        ge=1,
        description="model 'local': CPU threads of the server (default: every "
        "core this process may use; training waits for each decision anyway)",
    )

    @field_validator("gguf")
    @classmethod
    def _a_gguf_file(cls, value: Path | None) -> Path | None:
        if value is None:
            return value
        if not value.is_file():
            raise ValueError(f"no such file: {value}")
        with value.open("rb") as fh:
            magic = fh.read(len(GGUF_MAGIC))
        if magic != GGUF_MAGIC:
            raise ValueError(
                f"{value} is not a GGUF file (it starts with {magic!r}, not {GGUF_MAGIC!r})"
            )
        return value

    @model_validator(mode="after")
    def _local_settings_need_local(self) -> LLMConfig:
        given = [k for k in LOCAL_SETTINGS if k in self.model_fields_set]
        if given and self.model != LOCAL_MODEL:
            raise ValueError(
                f"{', '.join(given)}: settings of model 'local' (the runner's "
                f"embedded server), not of {self.model!r}"
            )
        return self


#: Repairs asked of the shipped Gemma 3 270M unless ``repair_attempts`` is given: in its
#: params probe with two repairs (docs/probe/local-params-2-repairs) none of 46 repairs
#: gave a valid answer, and each one cost a whole prompt more. A ``gguf`` file keeps
#: the teacher's default.
SHIPPED_REPAIRS = 0
#: What the shipped Gemma 3 270M gets unless the options say otherwise, as measured with
#: ``runner probe`` (README, "Can your model teach?"): the moves mode (no invalid answer
#: in 64, where params gave 92 % out of bounds), a 600 s timeout (a decision took up to
#: 142 s on a loaded machine, past the teacher's 60 s) and no repairs. config.json's
#: ``resolved`` record lists those that applied (``defaults``).
DEFAULTS_FROM = "runner probe --model local (README: Can your model teach?)"
SHIPPED_DEFAULTS: dict[str, Any] = {
    "answer": "moves",
    "timeout": 600.0,
    "repair_attempts": SHIPPED_REPAIRS,
}


def shipped_defaults(options: dict[str, Any]) -> dict[str, Any]:
    """The `SHIPPED_DEFAULTS` that apply to ``options`` of an LLM teacher: those not given,
    when they ask for model 'local' without a ``gguf`` file of their own; else none."""
    if options.get("model", ClientSettings.model_fields["model"].default) != LOCAL_MODEL:
        return {}
    if options.get("gguf") is not None:
        return {}
    return {k: v for k, v in SHIPPED_DEFAULTS.items() if k not in options}
