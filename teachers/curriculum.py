"""The decision core: when a teacher is asked, what it is told, what its answer does.

`CurriculumCore` is the one place that turns a teacher's answers into a curriculum. It
is shared by the runner's loop (Algorithm 2, ``acl_llm.runner.experiment.loop.CurriculumRun``)
and by `CurriculumEnv` (a gymnasium env any training loop can step), so that the two
cannot drift. It holds the curriculum so far (one `CurriculumEntry` per environment,
with the steps spent on it), the metrics rows, the decisions counted, the history the
teacher reads, and the generator that seeds each new environment. It never builds an
environment nor steps a learner: its callers do, with the seed it hands out.

A ``"chunk"`` teacher is asked after every `chunk_length` steps (`Teacher.horizon` of
P_feedback) through `feedback` and `apply`; an ``"episode"`` teacher at every episode
end through `episode_end`. Steps are counted by the caller and passed in as ``step`` (the
learner's step in the runner, the env's own count in `CurriculumEnv`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from acl_llm.envs import EnvFamily, EnvParams

from .base import EnvRecord, Feedback, Teacher

#: What a decision did: kept the environment, switched to a new one, or ended the run
#: (a chunk teacher asked for more than N_envs environments).
DecisionKind = Literal["keep", "switch", "stop"]

#: ``Feedback.rows_source`` when the rows are greedy evaluations reported by the loop.
EVALUATION = "evaluation"
#: ``Feedback.rows_source`` when no evaluation was reported: rows of training episodes.
TRAINING_EPISODES = "training episodes"


@dataclass
class CurriculumEntry:
    """One environment of the curriculum as trained."""

    params: EnvParams
    steps: int = 0

    def to_json(self) -> dict[str, object]:
        return {"params": self.params.as_dict(), "steps": self.steps}


@dataclass(frozen=True)
class Decision:
    """The outcome of one decision; ``seed`` seeds the new environment of a switch."""

    kind: DecisionKind
    params: EnvParams
    seed: int | None = None


@dataclass
class CurriculumCore:
    """A teacher's decisions as a curriculum (see the module docstring).

    Attributes:
        horizon: P_feedback, the default chunk between decisions of a chunk teacher.
        n_envs: N_envs; a chunk teacher asking for one environment more stops the run
            (None: no limit).
        rows_source: what the rows are, passed on as ``Feedback.rows_source``.
    """

    family: EnvFamily
    teacher: Teacher
    env_rng: np.random.Generator
    horizon: int
    n_envs: int | None = None
    entries: list[CurriculumEntry] = field(default_factory=list)
    rows: list[dict[str, float]] = field(default_factory=list)
    decisions: int = 0
    history: list[EnvRecord] = field(default_factory=list)
    #: The step up to which steps have been added to the current entry.
    credited: int = 0
    rows_source: str = EVALUATION

    @property
    def current(self) -> CurriculumEntry:
        return self.entries[-1]

    @property
    def index(self) -> int:
        """Index of the current environment in the curriculum."""
        return len(self.entries) - 1

    def begin(self, step: int, params: EnvParams) -> int:
        """Start the curriculum at ``step`` with the teacher's first answer; its env's seed."""
        self.credited = step
        return self.switch(params)

    def switch(self, params: EnvParams, left: int | None = None) -> int:
        """Make ``params`` the current environment; the seed its env is built with.
        ``left``: the entry the history records as left (default: the current one)."""
        params = self.family.params(params)
        if self.entries:
            i = self.index if left is None else left
            self.history.append(
                EnvRecord(
                    index=i,
                    params=self.entries[i].params,
                    steps=self.entries[i].steps,
                    final_return=self.last_return(i),
                )
            )
        self.entries.append(CurriculumEntry(params))
        return int(self.env_rng.integers(2**31 - 1))

    def credit(self, step: int) -> None:
        """Add the steps taken since the last credit (up to ``step``) to the current entry."""
        self.current.steps += step - self.credited
        self.credited = step

    def chunk_length(self, left: int | None = None) -> int:
        """Steps until a chunk teacher's next decision (at most ``left``)."""
        n = self.teacher.horizon(self.horizon)
        return n if left is None else min(n, left)

    def add_rows(self, rows: list[dict[str, float]]) -> list[dict[str, float]]:
        """Keep metrics rows of the current environment (tagged with its index)."""
        new = [{**r, "env_index": self.index} for r in rows]
        self.rows.extend(new)
        return new

    def feedback(self, step: int, played: int | None = None, **episode: float | int) -> Feedback:
        """What the teacher reads at ``step`` (``episode``: the episode teacher's return
        and length; ``played``: the entry they were played on, by default the current one)."""
        entry = self.current if played is None else self.entries[played]
        return Feedback(
            step=step,
            env_index=self.index if played is None else played,
            params=entry.params,
            steps_in_env=entry.steps + (step - self.credited if played is None else 0),
            rows=tuple(self.rows),
            history=tuple(self.history),
            rows_source=self.rows_source,
            **episode,  # type: ignore[arg-type]
        )

    def apply(self, proposal: EnvParams, step: int) -> Decision:
        """A chunk teacher's answer at ``step``: keep, switch, or stop at N_envs."""
        self.decisions += 1
        self.credit(step)
        if proposal == self.current.params:
            return Decision("keep", self.current.params)
        if self.n_envs is not None and len(self.entries) >= self.n_envs:
            return Decision("stop", self.current.params)
        seed = self.switch(proposal)
        return Decision("switch", self.current.params, seed)

    def episode_end(
        self,
        step: int,
        episode_return: float,
        episode_length: int,
        episode_score: float | None = None,
        played: int | None = None,
    ) -> Decision:
        """Ask an episode teacher at the end of an episode (with the learner's score of it,
        when there is one); a switch plays from the next one. ``played``: the entry the
        episode was played on when it is not the current one (one of many workers)."""
        episode: dict[str, float | int] = {
            "episode_return": episode_return,
            "episode_length": episode_length,
        }
        if episode_score is not None:
            episode["episode_score"] = episode_score
        fb = self.feedback(step, played, **episode)
        proposal = self.teacher.next(fb)
        self.decisions += 1
        if proposal == fb.params:
            return Decision("keep", fb.params)
        self.credit(step)
        seed = self.switch(proposal, played)
        return Decision("switch", self.current.params, seed)

    def drop_unplayed(self) -> None:
        """Drop an episode teacher's proposal after the very last episode (never played)."""
        if len(self.entries) > 1 and self.current.steps == 0:
            self.entries.pop()

    def last_return(self, index: int) -> float | None:
        """The last evaluation return logged on environment ``index``."""
        for row in reversed(self.rows):
            if int(row["env_index"]) == index:
                return row["eval_return_mean"]
        return None

    # -- state -------------------------------------------------------------------------
    def state_dict(self) -> dict[str, Any]:
        """Curriculum, rows, decisions, history, credit, generator and teacher state."""
        return {
            "curriculum": [c.to_json() for c in self.entries],
            "rows": list(self.rows),
            "decisions": self.decisions,
            "history": [
                {
                    "index": h.index,
                    "params": h.params.as_dict(),
                    "steps": h.steps,
                    "final_return": h.final_return,
                }
                for h in self.history
            ],
            "credited": self.credited,
            "env_rng": self.env_rng.bit_generator.state,
            "teacher": self.teacher.state_dict(),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        fam = self.family
        self.entries = [
            CurriculumEntry(fam.params(c["params"]), c["steps"]) for c in state["curriculum"]
        ]
        self.rows = list(state["rows"])
        self.decisions = state["decisions"]
        self.history = [
            EnvRecord(
                index=h["index"],
                params=fam.params(h["params"]),
                steps=h["steps"],
                final_return=h["final_return"],
            )
            for h in state["history"]
        ]
        self.credited = state["credited"]
        self.env_rng.bit_generator.state = state["env_rng"]
        self.teacher.load_state_dict(state["teacher"])
