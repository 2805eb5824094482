"""The paper's teacher: an LLM reads the training report and picks the next environment.

At each decision the teacher builds the prompt (`PromptBuilder`), asks the model
(`LLMClient.complete`, retried on transport errors) and validates the answer with the
family's parameter model (`parse_params`). An invalid answer is sent back with the
reason and the model asked again, at most ``repair_attempts`` times. When no valid
answer comes, the teacher keeps the current environment (the family's default
parameters at the very start), logs a warning and records the failure: an LLM failure
never ends a run. Every exchange goes to ``transcript.jsonl`` in ``run_dir``.

The teacher's state counts its decisions and calls. A teacher restored from it (a
resumed run) reopens the transcript and answers each call the transcript already holds
(made after the checkpoint, before the run was killed) from the record, without asking
the model again; the run then continues as if never interrupted.
"""

from __future__ import annotations

import logging
from typing import Any

import numpy as np

from acl_llm.envs import EnvParams

from ..base import Feedback, Teacher, TeacherError
from .client import LLMCallError, LLMClient, ModelUnreachable, is_mock, redact_url
from .config import LOCAL_MODEL, LOCAL_SETTINGS, LLMConfig
from .failures import EndpointRefused, refused_message
from .feedback import FeedbackOptions
from .moves import apply_move, move_schema, parse_move, start_params
from .parse import AnswerError, parse_params
from .prompts import MOVE_STEPS, PromptBuilder, PromptSet, response_schema
from .transcript import FILENAME, Transcript, redacted, summarize

log = logging.getLogger(__name__)


class LLMTeacher(Teacher[LLMConfig]):
    """The paper's method: an LLM reads each training report and picks the next environment.

    Reached through litellm; it answers with parameters or a move of difficulty (the
    module docstring has the details)."""

    def __post_init__(self) -> None:
        super().__post_init__()
        cfg = self.config
        if cfg.model == LOCAL_MODEL:
            raise TeacherError(
                "model 'local' is served by the runner (runner compare --teacher llm "
                "--model local, with the [local] extra installed); a teacher built by hand "
                "needs a litellm model string and api_base"
            )
        client_seed, mock_seed = (int(x) for x in self.rng.integers(2**31 - 1, size=2))
        self.prompts = PromptSet.load(cfg.prompts)
        seed = cfg.seed if cfg.seed is not None or not is_mock(cfg.model) else mock_seed
        self.client = LLMClient(
            cfg.model_copy(update={"seed": seed}),  # an LLMConfig holds the ClientSettings
            rng=np.random.default_rng(client_seed),
            schema=move_schema() if cfg.answer == "moves" else response_schema(self.family.space),
        )
        self.client.check_key()
        self.builder = make_builder(
            self.family,
            self.prompts,
            cfg.downsample,
            cfg.min_points,
            cfg.token_budget,
            self.client.count_tokens,
            cfg.answer,
            (cfg.move_small, cfg.move_large),
        )
        self.transcript: Transcript | None = None
        self._decision = 0  # decisions made so far
        self._call = 0  # calls made so far (exchanges in the transcript)
        self._resumed = False

    # -- the Teacher interface ----------------------------------------------------------------
    def initial(self) -> EnvParams:
        return self._decide("initial", self.builder.initial_messages(), None)

    def next(self, feedback: Feedback) -> EnvParams:
        return self._decide("next", self.builder.next_messages(feedback), feedback)

    def summary(self) -> dict[str, Any]:
        return summarize(self._records().records)

    def state_dict(self) -> dict[str, Any]:
        state = {
            **super().state_dict(),
            "decision": self._decision,
            "call": self._call,
            "client_rng": self.client.rng.bit_generator.state,
        }
        if self.transcript is not None and self.transcript.path is None:
            state["records"] = list(self.transcript.records)  # no file to read them back
        return state

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Continue from ``state``: the transcript in ``run_dir`` is reopened, not
        started again, and calls it already holds are answered from it."""
        super().load_state_dict(state)
        self._decision = int(state["decision"])
        self._call = int(state["call"])
        self.client.rng.bit_generator.state = state["client_rng"]
        self._resumed = True
        self.transcript = None
        if "records" in state:
            self.transcript = Transcript(None)
            self.transcript.records = list(state["records"])

    # -- one decision ---------------------------------------------------------------------------
    def _decide(
        self, kind: str, messages: list[dict[str, str]], feedback: Feedback | None
    ) -> EnvParams:
        cfg = self.config
        decision = self._decision
        self._decision += 1
        where = {
            "decision": decision,
            "kind": kind,
            "step": feedback.step if feedback else 0,
            "env_index": feedback.env_index if feedback else None,
        }
        calls: list[int] = []
        reason = "no valid answer"
        for attempt in range(cfg.repair_attempts + 1):
            call = self._call
            self._call += 1
            calls.append(call)
            exchange = {
                "type": "exchange",
                "call": call,
                **where,
                "attempt": attempt,
                "model": cfg.model,
                "response_format": self.client.format_kind,
                "messages": messages,
            }
            record = self._recorded(exchange) or self._records().append(
                self._ask(exchange, feedback)
            )
            if record["outcome"] == "call_error":
                reason = f"call failed: {record['error']}"
                break
            if record["outcome"] == "invalid":
                reason = f"invalid answer: {record['error']}"
                messages = self.builder.repair_messages(messages, record["raw"], record["error"])
                continue
            chosen = self._snap(self.family.params(record["params"]), feedback)
            self._note(
                {
                    "type": "decision",
                    **where,
                    "params": chosen.as_dict(),
                    "source": "llm",
                    "calls": calls,
                }
            )
            return chosen
        fallback = feedback.params if feedback else self._default()
        log.warning(
            "LLM teacher (%s), decision %d: %s; keeping %s",
            cfg.label or cfg.model,
            decision,
            reason,
            "the current environment" if feedback else "default parameters",
        )
        self._note(
            {
                "type": "decision",
                **where,
                "params": fallback.as_dict(),
                "source": "fallback",
                "calls": calls,
                "reason": reason,
            }
        )
        return fallback

    def _ask(self, exchange: dict[str, Any], feedback: Feedback | None) -> dict[str, Any]:
        """The record of one call: the model asked and its answer validated (in the
        moves mode, turned into parameters from the current ones)."""
        try:
            done = self.client.complete(exchange["messages"])
        except LLMCallError as exc:
            record = {
                **exchange,
                "outcome": "call_error",
                "raw": None,
                "params": None,
                "error": str(exc),
                "prompt_tokens": 0,
                "completion_tokens": 0,
                "cost_usd": 0.0,
                "priced": False,
                "latency_s": 0.0,
                "retries": exc.retries,
                "failures": list(exc.failures),
            }
            if exc.refusal is not None:
                record["refusal"] = exc.refusal
            if (exc.unreachable or exc.refusal) and exchange["kind"] == "initial":
                self._records().append(record)
                if exc.unreachable:
                    raise ModelUnreachable(self._unreachable(exc)) from exc
                model, endpoint = self.client.settings.model, self.client.endpoint()
                raise EndpointRefused(refused_message(model, endpoint, exc)) from exc
            return record
        figures = {
            "prompt_tokens": done.prompt_tokens,
            "completion_tokens": done.completion_tokens,
            "cost_usd": done.cost_usd,
            "priced": done.priced,
            "latency_s": round(done.latency_s, 6),
            "retries": done.retries,
            "failures": list(done.failures),
            "response_model": done.response_model,
        }
        moved: dict[str, Any] = {}
        try:
            if self.config.answer == "moves":
                move = parse_move(done.text)
                here = feedback.params if feedback else start_params(self.family)
                params = apply_move(
                    self.family, here, move, self.config.move_small, self.config.move_large
                )
                moved = {"move": move.as_dict()}
            else:
                params = parse_params(done.text, self.family)
        except AnswerError as exc:
            return {
                **exchange,
                "outcome": "invalid",
                "raw": done.text,
                "params": None,
                "error": str(exc),
                **figures,
            }
        return {
            **exchange,
            "outcome": "ok",
            "raw": done.text,
            "params": params.as_dict(),
            **moved,
            "error": None,
            **figures,
        }

    def _unreachable(self, exc: LLMCallError) -> str:
        s = self.client.settings
        return (
            f"model {s.model} cannot be reached at {self.client.endpoint()}: "
            f"{exc.retries + 1} attempts ({exc.retries} retries with backoff, "
            f"{s.timeout:g} s timeout each) all failed without an answer (last: "
            f"{exc.failures[-1] if exc.failures else exc}); nothing was trained. Start "
            "the model's server or check --model and --api-base"
        )

    # -- a resumed run: the transcript's calls answered from it --------------------------
    def _recorded(self, exchange: dict[str, Any]) -> dict[str, Any] | None:
        """The transcript's record of this call when a resumed run made it before, for
        the same messages; None when the model must be asked."""
        records = self._records()
        found = next(
            (
                r
                for r in records.records
                if r["type"] == "exchange" and r["call"] == exchange["call"]
            ),
            None,
        )
        if found is None:
            return None
        same = all(found.get(k) == v for k, v in redacted(exchange).items())
        if same:
            log.debug("call %d answered from the transcript", exchange["call"])
            return found
        self._forget(
            exchange["call"],
            exchange["decision"],
            f"call {exchange['call']} was recorded for another request",
        )
        return None

    def _note(self, decision: dict[str, Any]) -> None:
        """Append a decision record, unless a resumed run recorded the same one before."""
        records = self._records()
        index = decision["decision"]
        found = next(
            (r for r in records.records if r["type"] == "decision" and r["decision"] == index), None
        )
        if found is not None:
            if found["params"] == decision["params"] and found["source"] == decision["source"]:
                return
            self._forget(self._call, index, f"decision {index} was recorded differently")
        records.append(decision)

    def _forget(self, call: int, decision: int, why: str) -> None:
        """Drop the transcript's records from ``call`` and ``decision`` on: the resumed
        run no longer follows them (settings or code changed since they were made)."""
        log.warning(
            "transcript %s: %s; dropping the records from there and asking the model again",
            self._records().path,
            why,
        )
        self._records().keep(
            lambda r: (
                not (
                    (r["type"] == "exchange" and r["call"] >= call)
                    or (r["type"] == "decision" and r["decision"] >= decision)
                )
            )
        )

    def _default(self) -> EnvParams:
        """The first environment when the model gives none: the family's default
        parameters, or the easiest corner of the space when it has none."""
        if self.family.default_params:
            return self.family.params(self.family.default_params)
        easiest = self.family.space.from_difficulty(np.zeros(len(self.family.space.specs)))
        return self.family.params(easiest)

    def _snap(self, params: EnvParams, feedback: Feedback | None) -> EnvParams:
        """The current parameters when ``params`` differ from them by a rounding only."""
        if feedback is None:
            return params
        space = self.family.space
        gap = np.abs(space.to_array(params) - space.to_array(feedback.params))
        spans = np.array([s.span for s in space.specs])
        return (
            feedback.params if bool(np.all(gap <= self.config.keep_tolerance * spans)) else params
        )

    def _records(self) -> Transcript:
        """The transcript, opened on first use in ``run_dir`` (memory only without one);
        a resumed teacher reopens the one it wrote before."""
        if self.transcript is None:
            path = self.run_dir / FILENAME if self.run_dir is not None else None
            self.transcript = Transcript(path, reuse=self._resumed)
        if not self.transcript.records:
            if self._resumed and self._call:
                log.warning(
                    "resuming without the transcript of the first %d calls (%s)",
                    self._call,
                    self.transcript.path,
                )
            cfg = self.config
            self.transcript.append(
                {
                    "type": "header",
                    "model": cfg.model,
                    "label": cfg.label or cfg.model,
                    "api_base": redact_url(cfg.api_base),
                    "family": self.family.name,
                    "response_format": self.client.format_kind,
                    "seed": self.client.settings.seed,
                    "prompts": self.prompts.source,
                    "templates": self.prompts.texts,
                    "feedback": {
                        "downsample": cfg.downsample,
                        "min_points": cfg.min_points,
                        "token_budget": cfg.token_budget,
                    },
                    "settings": cfg.model_dump(
                        mode="json", exclude={"prompts", "api_base", *LOCAL_SETTINGS}
                    ),
                }
            )
        return self.transcript


def make_builder(
    family: Any,
    prompts: PromptSet,
    downsample: float,
    min_points: int,
    token_budget: int,
    count_tokens: Any,
    answer: str = "params",
    move_steps: tuple[float, float] = MOVE_STEPS,
) -> PromptBuilder:
    """The prompt builder of a teacher's settings (shared with the transcript replay)."""
    return PromptBuilder(
        family,
        prompts,
        FeedbackOptions(share=downsample, min_points=min_points),
        token_budget,
        count_tokens,
        answer=answer,
        move_steps=move_steps,
    )
