"""Algorithm 2 of the paper, for any teacher and learner.

`CurriculumRun` holds everything one run owns (learner, teacher, family, generator,
curriculum so far, metrics rows), so a caller can hold several side by side.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass, field

import gymnasium as gym
import numpy as np

from acl_llm.envs import EnvFamily, EnvParams
from acl_llm.learners import Learner
from acl_llm.teachers import EnvRecord, Feedback, Teacher

log = logging.getLogger(__name__)

#: Called after each piece of training with (new metrics rows, steps just taken).
ProgressHook = Callable[[list[dict[str, float]], int], None]


@dataclass
class CurriculumEntry:
    """One environment of the curriculum as trained."""

    params: EnvParams
    steps: int = 0

    def to_json(self) -> dict[str, object]:
        return {"params": self.params.as_dict(), "steps": self.steps}


@dataclass
class CurriculumRun:
    """One learner taught by one teacher (Algorithm 2).

    Attributes:
        steps_per_env: P_feedback, the default chunk between decisions.
        n_envs: N_envs; the run ends when the teacher asks for one more environment.
        total_steps: T; the run ends when the learner has taken this many steps.
        eval_episodes: copies of the current environment evaluated at each eval point.
    """

    family: EnvFamily
    learner: Learner
    teacher: Teacher
    env_rng: np.random.Generator
    steps_per_env: int
    n_envs: int
    total_steps: int
    eval_episodes: int
    eval_every: int
    curriculum: list[CurriculumEntry] = field(default_factory=list)
    rows: list[dict[str, float]] = field(default_factory=list)
    decisions: int = 0

    def run(self, progress: ProgressHook | None = None) -> None:
        """Train until N_envs environments are done, T steps are taken or the teacher is done."""
        self._switch(self.teacher.initial())
        while self.steps_done < self.total_steps:
            left = self.total_steps - self.steps_done
            chunk = min(self.teacher.horizon(self.steps_per_env), left)
            self._train(chunk, progress)
            if self.steps_done >= self.total_steps or self.teacher.done():
                break
            if self.teacher.decides == "chunk":
                proposal = self.teacher.next(self._feedback())
                self.decisions += 1
                if proposal != self.current.params:
                    if len(self.curriculum) >= self.n_envs:
                        log.info("N_envs=%d environments trained; stopping", self.n_envs)
                        break
                    self._switch(proposal)

    @property
    def steps_done(self) -> int:
        return sum(s.steps for s in self.curriculum)

    @property
    def current(self) -> CurriculumEntry:
        return self.curriculum[-1]

    def _switch(self, params: EnvParams) -> None:
        params = self.family.params(params)
        self.curriculum.append(CurriculumEntry(params))
        seed = int(self.env_rng.integers(2**31 - 1))
        self._env = self.family.make(params, seed)
        if self.teacher.decides == "chunk" or not self.curriculum[:-1]:
            # Episode teachers switch every episode; their runs are evaluated on the
            # first environment's copies rather than rebuilding copies each episode.
            self._eval_envs = [
                self.family.make(params, seed + 1 + i) for i in range(self.eval_episodes)
            ]
        log.debug("environment %d: %s", len(self.curriculum) - 1, params)

    def _train(self, steps: int, progress: ProgressHook | None) -> None:
        hook = self._on_episode_end if self.teacher.decides == "episode" else None
        left = steps
        while left > 0:
            piece = min(left, self.eval_every)
            start = self.learner.step
            self._piece_start = start
            result = self.learner.train(
                self._env, piece, eval_envs=self._eval_envs, on_episode_end=hook
            )
            self.current.steps += self.learner.step - self._piece_start
            new_rows = [{**r, "env_index": len(self.curriculum) - 1} for r in result.rows]
            self.rows.extend(new_rows)
            left -= piece
            if progress:
                progress(new_rows, piece)

    def _on_episode_end(self, ret: float, length: int) -> gym.Env | None:
        """Episode teachers decide here; a new environment starts from the next episode."""
        fb = self._feedback(episode_return=ret, episode_length=length)
        proposal = self.teacher.next(fb)
        self.decisions += 1
        if proposal == self.current.params:
            return None
        self.current.steps += self.learner.step - self._piece_start
        self._piece_start = self.learner.step
        self._switch(proposal)
        return self._env

    def _feedback(self, **episode: float | int) -> Feedback:
        history = tuple(
            EnvRecord(
                index=i,
                params=s.params,
                steps=s.steps,
                final_return=self._last_return(i),
            )
            for i, s in enumerate(self.curriculum[:-1])
        )
        return Feedback(
            step=self.learner.step,
            env_index=len(self.curriculum) - 1,
            params=self.current.params,
            steps_in_env=self.current.steps,
            rows=tuple(self.rows),
            history=history,
            **episode,  # type: ignore[arg-type]
        )

    def _last_return(self, index: int) -> float | None:
        for row in reversed(self.rows):
            if int(row["env_index"]) == index:
                return row["eval_return_mean"]
        return None
