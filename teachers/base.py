"""The teacher contract.

A teacher picks the parameters of the environment a learner trains on. The runner asks
it at decision points and it answers with parameters: the same parameters mean "keep
training here", others mean "switch to this environment" (the learner keeps its
weights). A teacher sees only `Feedback` (numbers and parameters), never the learner.

Two kinds of decision point exist, named by `Teacher.decides`:

* ``"chunk"``: after every `Teacher.horizon` environment steps (LLM, rules, random
  order, replay). The feedback holds the metrics rows logged so far.
* ``"episode"``: at every episode end (ALP-GMM, domain randomization). The feedback
  holds the return of the episode that just ended.

A teacher keeps its own state; `state_dict`/`load_state_dict` save and restore it.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar, Generic, Literal, TypeVar, get_args, get_origin

import numpy as np
from pydantic import ConfigDict

from acl_llm.envs import EnvFamily, EnvParams
from acl_llm.envs.settings import Settings


class TeacherError(RuntimeError):
    """A teacher cannot answer (e.g. a replay asked for more than was recorded)."""


@dataclass(frozen=True)
class EnvRecord:
    """One environment of the curriculum so far: its parameters and how it went."""

    index: int
    params: EnvParams
    steps: int
    final_return: float | None = None


@dataclass(frozen=True)
class Feedback:
    """What a teacher reads at a decision point.

    Attributes:
        step: learner steps over the whole run.
        env_index: index of the current environment in the curriculum (0-based).
        params: the current environment's parameters.
        steps_in_env: steps spent on the current environment so far.
        rows: every metrics row of the run so far (keys as in ``metrics.jsonl``: step,
            env_index, eval_return_mean/max/min, eval_length_mean, loss,
            q_mean/max/min, epsilon).
        history: the environments trained before the current one, oldest first.
        episode_return: for ``"episode"`` teachers, the return of the episode that ended.
        episode_length: its length.
        rows_source: ``"evaluation"`` when the rows are greedy evaluations (the runner,
            or a loop calling ``CurriculumEnv.report``); ``"training episodes"`` when
            they were built from training episodes because the loop reported none.
        episode_score: for ``"episode"`` teachers, the learner's score of the episode
            that ended, when the learner reports one (DQN: the mean absolute TD error of
            its transitions); None otherwise. Teachers that need it say so with
            `Teacher.needs_score`.
    """

    step: int
    env_index: int
    params: EnvParams
    steps_in_env: int
    rows: tuple[dict[str, float], ...] = ()
    history: tuple[EnvRecord, ...] = ()
    episode_return: float | None = None
    episode_length: int | None = None
    rows_source: str = "evaluation"
    episode_score: float | None = None

    def require_return(self, teacher: str) -> float:
        """``episode_return``, which an ``"episode"`` teacher needs; `TeacherError`
        (naming ``teacher``) when the feedback has none."""
        if self.episode_return is None:
            raise TeacherError(f"{teacher} decides per episode: its feedback needs episode_return")
        return self.episode_return

    def current_rows(self) -> list[dict[str, float]]:
        """Metrics rows of the current environment only."""
        return [r for r in self.rows if int(r["env_index"]) == self.env_index]


class TeacherConfig(Settings):
    """Base of a teacher's settings; subclasses add fields. Unknown keys are refused."""

    model_config = ConfigDict(extra="forbid", frozen=True)


#: The settings model of a teacher: `Teacher`'s generic parameter.
ConfigT = TypeVar("ConfigT", bound=TeacherConfig)


def _no_settings() -> Any:
    """The default ``config``: no settings (a teacher whose `Config` has fields is given
    one, `Teacher.__post_init__` checks that)."""
    return TeacherConfig()


@dataclass
class Teacher(ABC, Generic[ConfigT]):
    """Base class of every teacher.

    A subclass names its pydantic settings once, as the generic parameter
    (``class RuleTeacher(Teacher[RuleConfig])``): that sets `Config`, which the registry
    validates options with, and types ``config``. It implements `initial` and `next`.
    Teachers are built as ``Teacher(family, config, rng)`` by the runner.

    ``run_dir`` is where the teacher may write files of its own (e.g. the LLM teacher's
    transcript): the runner sets it to the model's run directory before calling
    `initial`; it stays None when nothing should be written.
    """

    #: The settings model, taken from the generic parameter (see `__init_subclass__`).
    Config: ClassVar[type[TeacherConfig]] = TeacherConfig
    #: Which decision points the teacher wants: ``"chunk"`` or ``"episode"``.
    decides: ClassVar[Literal["chunk", "episode"]] = "chunk"
    #: The teacher trains branches of the learner to decide (the runner's oracle): a
    #: driver of many runs batches the branches of their decisions.
    lookahead: ClassVar[bool] = False

    #: What the teacher does during its warm-up (`warmup_episodes`), for ``runner list``,
    #: the docs and the warning of a run that ends inside it; "" when it has none.
    warmup_what: ClassVar[str] = ""

    family: EnvFamily
    config: ConfigT = field(default_factory=_no_settings)
    rng: np.random.Generator = field(default_factory=lambda: np.random.default_rng(0))
    run_dir: Path | None = None

    def __init_subclass__(cls, **kwargs: Any) -> None:
        """``Config`` from the class's own generic parameter: ``Teacher[RuleConfig]``
        gives `RuleConfig`; a type variable (a generic subclass) gives its bound."""
        super().__init_subclass__(**kwargs)
        for base in cls.__dict__.get("__orig_bases__", ()):
            origin = get_origin(base)
            if isinstance(origin, type) and issubclass(origin, Teacher):
                (arg,) = get_args(base)
                found = arg.__bound__ if isinstance(arg, TypeVar) else arg
                if not (isinstance(found, type) and issubclass(found, TeacherConfig)):
                    raise TypeError(f"{cls.__name__}: {found!r} is not a TeacherConfig")
                cls.Config = found

    def __post_init__(self) -> None:
        """Check that ``config`` is the teacher's `Config`; subclasses that set up state
        here call ``super().__post_init__()`` first."""
        if not isinstance(self.config, self.Config):
            raise TypeError(
                f"{type(self).__name__} takes a {self.Config.__name__}, "
                f"not a {type(self.config).__name__}"
            )

    @abstractmethod
    def initial(self) -> EnvParams:
        """The parameters of the first environment."""

    @abstractmethod
    def next(self, feedback: Feedback) -> EnvParams:
        """The parameters to train on next: ``feedback.params`` to keep, others to switch."""

    @classmethod
    def warmup_episodes(cls, config: Any, dims: int) -> int:
        """Episodes an ``"episode"`` teacher plays before feedback can first change what it
        draws (ALP-GMM's bootstrap, RIAC's first split, a buffer filled...): a run that
        ends inside them trained on the warm-up's curriculum (`warmup_what`), not the
        teacher's. 0: none (every chunk teacher).

        Args:
            config: the teacher's settings (its `Config`).
            dims: the number of parameters of the family's space.

        Returns:
            The warm-up's length in episodes, from the settings alone.
        """
        return 0

    def warmup(self) -> int:
        """`warmup_episodes` of this teacher's settings and family."""
        return type(self).warmup_episodes(self.config, len(self.family.space.specs))

    def horizon(self, default: int) -> int:
        """Steps to train before the next ``"chunk"`` decision (``default``: P_feedback)."""
        return default

    def needs_score(self) -> bool:
        """True when the teacher reads ``Feedback.episode_score`` (a learner-side score,
        e.g. PLR's): the runner then refuses, before any work, a learner reporting none."""
        return False

    def done(self) -> bool:
        """True when the teacher has nothing more to give (the run then ends)."""
        return False

    def summary(self) -> dict[str, Any]:
        """Figures the teacher wants in ``summary.json`` (calls, tokens, failures...)."""
        return {}

    def state_dict(self) -> dict[str, Any]:
        """Everything needed to continue exactly; the default holds the generator."""
        return {"rng": self.rng.bit_generator.state}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.rng.bit_generator.state = state["rng"]
