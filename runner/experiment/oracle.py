"""The lookahead oracle, teacher ``oracle``: what a greedy chunk teacher could reach.

At each decision it clones the learner into one branch per candidate environment (the
moves easier / keep / harder of the current one, or K environments drawn from the
space), trains every branch for one chunk from the same state, on environments built
with the same seed, scores each on a validation set drawn apart from the test set, and
answers with the best candidate (the first of equal scores: keep before a move). The run
then trains that chunk itself, from the same state, on its own training env.

It is privileged: it needs the learner's state, so the runner hands it the learner
(`OracleTeacher.attach`, from `models`); branches are built together
(`Learner.for_envs`) from the learner's full state (`state_dict`/`load_state_dict`,
replay memory included) and trained in one batch (`Learner.train_together`). Every
decision's candidates and branch scores are kept (``summary.json``'s
``oracle_decisions``): labels grounded in training. Its state (generator, decisions) is
in every checkpoint, so a resumed run makes the same decisions.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
from pydantic import Field

from acl_llm.envs import EnvParams
from acl_llm.learners import Learner, TrainJob
from acl_llm.runner.experiment.evaluation import evaluate_test_set
from acl_llm.teachers import Feedback, Teacher, TeacherConfig, TeacherError


class OracleConfig(TeacherConfig):
    """Settings of the lookahead oracle."""

    mode: Literal["moves", "sample"] = Field(
        "moves",
        description="candidates: easier / keep / harder moves, or draws from the space",
    )
    step: float = Field(
        0.25, gt=0.0, le=1.0, description="moves: change of every parameter's difficulty"
    )
    candidates: int = Field(4, ge=2, description="sample: candidates (keep and K-1 draws)")
    validation_envs: int = Field(5, ge=1, description="environments of the validation set")
    validation_episodes: int = Field(2, ge=1, description="episodes per validation env")


def validation_seed(test_seed: int) -> int:
    """The oracle's validation draw: derived from the test seed, apart from the test set
    and from the runner's own validation set (`evaluation.validation_set`)."""
    return int(np.random.SeedSequence([test_seed, 3]).generate_state(1)[0])


@dataclass
class OracleTeacher(Teacher[OracleConfig]):
    """Lookahead ceiling (privileged): trains a branch per candidate, keeps the best."""

    decisions: list[dict[str, Any]] = field(default_factory=list)
    _learner: Learner | None = field(default=None, init=False, repr=False)
    _horizon: int = field(default=0, init=False, repr=False)
    _validation: list[EnvParams] = field(default_factory=list, init=False, repr=False)
    _validation_seed: int = field(default=0, init=False, repr=False)

    def attach(self, learner: Learner, horizon: int, test_seed: int) -> None:
        """Give the oracle the learner it teaches, the chunk its branches train
        (P_feedback) and the test seed its validation set is derived from."""
        self._learner, self._horizon = learner, horizon
        seed = validation_seed(test_seed)
        self._validation = self.family.test_set(self.config.validation_envs, seed)
        self._validation_seed = seed + 1

    def initial(self) -> EnvParams:
        space = self.family.space
        if self.config.mode == "moves":
            n = len(space.specs)
            levels = [0.0, 0.5, 1.0]
            names = ["easiest", "middle", "hardest"]
            candidates = [space.from_difficulty(np.full(n, x)) for x in levels]
        else:
            candidates = space.sample(self.rng, self.config.candidates)
            names = [f"draw {i}" for i in range(len(candidates))]
        return self._lookahead([self.family.params(c) for c in candidates], names)

    def next(self, feedback: Feedback) -> EnvParams:
        space, params = self.family.space, feedback.params
        if self.config.mode == "moves":
            level = space.difficulty(params)
            candidates = [
                params,
                self.family.params(space.from_difficulty(level - self.config.step)),
                self.family.params(space.from_difficulty(level + self.config.step)),
            ]
            names = ["keep", "easier", "harder"]
        else:
            draws = space.sample(self.rng, self.config.candidates - 1)
            candidates = [params, *(self.family.params(d) for d in draws)]
            names = ["keep", *(f"draw {i}" for i in range(len(draws)))]
        return self._lookahead(candidates, names)

    def _lookahead(self, candidates: list[EnvParams], names: list[str]) -> EnvParams:
        learner = self._learner
        if learner is None:
            raise TeacherError("the oracle needs the runner's learner (OracleTeacher.attach)")
        cls = type(learner)
        seed = int(self.rng.integers(2**31))  # every branch's env: the same seed
        envs = [self.family.make(c, seed) for c in candidates]
        branches = cls.for_envs(envs[0], [learner.config] * len(candidates))
        for branch in branches:
            branch.load_state_dict(learner.state_dict(include_memory=True))
            branch.end_episode()  # each branch starts a fresh episode on its candidate
        jobs = [TrainJob(b, e, self._horizon) for b, e in zip(branches, envs, strict=True)]
        cls.train_together(jobs)
        scores = [self._score(b) for b in branches]
        for env in envs:
            env.close()
        best = int(np.argmax(scores))
        self.decisions.append(
            {
                "decision": len(self.decisions),
                "step": learner.step,
                "env_seed": seed,
                "candidates": [
                    {"move": n, "params": c.as_dict(), "score": s}
                    for n, c, s in zip(names, candidates, scores, strict=True)
                ],
                "chosen": best,
            }
        )
        return candidates[best]

    def _score(self, branch: Learner) -> float:
        records = evaluate_test_set(
            self.family,
            branch.act,
            self._validation,
            self.config.validation_episodes,
            self._validation_seed,
        )
        return float(np.mean([r["mean_return"] for r in records]))

    def summary(self) -> dict[str, Any]:
        return {"oracle_decisions": list(self.decisions)}

    def state_dict(self) -> dict[str, Any]:
        return {**super().state_dict(), "decisions": list(self.decisions)}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        super().load_state_dict(state)
        self.decisions = list(state["decisions"])
