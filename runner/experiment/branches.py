"""Lookahead branches: learners cloned from a run's state and trained for one chunk.

A lookahead teacher (the oracle, `oracle.OracleTeacher`) hands a `BranchRequest` (the
run's learner, one environment per branch, each branch's own learner seed or None) to
`train_branches`, which builds the branches of all requests that can share a batch with
one ``for_envs`` call, loads each from its run's full state (replay memory included) and
trains them with one ``train_together``, so that batched learners step every branch in
lock-step. Each branch ends as it would trained alone (the guarantee of
`Learner.train_together`), so batching changes no decision.

In a lock-step driver (`lockstep.run_together`) the lookahead teachers asked at the same
point each run in a thread of their own: a `BranchRound` collects their requests and,
once every member has handed one in or left without one, trains them all in one batch.
The oracles of K runs then train their K x candidates branches together, not K batches
one after another. A teacher finds the round it runs in with `current_round` (a context
variable the round sets in the member's thread while it asks).
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Sequence
from contextvars import ContextVar
from dataclasses import dataclass
from typing import Any, TypeVar

import gymnasium as gym

from acl_llm.learners import Learner, TrainJob

T = TypeVar("T")


@dataclass(frozen=True)
class BranchRequest:
    """Branches of ``learner``, one per env of ``envs``, each trained ``steps`` steps.

    ``reseeds[i]`` reseeds branch i's generators (`Learner.reseed`) after its state is
    loaded; None keeps the draws the run's own learner would make.
    """

    learner: Learner[Any]
    envs: Sequence[gym.Env]
    reseeds: Sequence[int | None]
    steps: int


def train_branches(requests: Sequence[BranchRequest]) -> list[list[Learner[Any]]]:
    """Every request's branches, trained: requests whose learners are of one class, with
    configs equal but for their seed and the same ``steps``, are built by one
    ``for_envs`` call and trained by one ``train_together``; others in turn."""
    groups: dict[tuple[type[Learner[Any]], int, str], list[int]] = {}
    for i, r in enumerate(requests):
        config = r.learner.config.model_dump_json(exclude={"seed"})
        groups.setdefault((type(r.learner), r.steps, config), []).append(i)
    out: list[list[Learner[Any]]] = [[] for _ in requests]
    for (cls, steps, _), members in groups.items():
        slots = [
            (i, env, reseed)
            for i in members
            for env, reseed in zip(requests[i].envs, requests[i].reseeds, strict=True)
        ]
        branches = cls.for_envs(slots[0][1], [requests[i].learner.config for i, _, _ in slots])
        states = {i: requests[i].learner.state_dict(include_memory=True) for i in members}
        for branch, (i, _, reseed) in zip(branches, slots, strict=True):
            branch.load_state_dict(states[i])
            if reseed is not None:
                branch.reseed(reseed)
            branch.end_episode()  # each branch starts a fresh episode on its own env
            out[i].append(branch)
        cls.train_together(
            [TrainJob(b, env, steps) for b, (_, env, _) in zip(branches, slots, strict=True)]
        )
    return out


_ROUND: ContextVar[BranchRound | None] = ContextVar("branch_round", default=None)


def current_round() -> BranchRound | None:
    """The round the calling thread asks in (`BranchRound.ask`), if any."""
    return _ROUND.get()


class BranchRound:
    """``members`` lookahead teachers asked together, each in its own thread: their
    branch requests train in one batch (`train_branches`) when the last member has
    handed its request in (`train`) or left without one (`ask` returning)."""

    def __init__(self, members: int) -> None:
        self._cond = threading.Condition()
        self._waiting = members
        self._requests: dict[int, BranchRequest] = {}
        self._results: dict[int, list[Learner[Any]]] | None = None
        self._error: BaseException | None = None

    def ask(self, ask: Callable[[], T]) -> T:
        """``ask()`` as a member of this round (in the calling thread)."""
        token = _ROUND.set(self)
        try:
            return ask()
        finally:
            _ROUND.reset(token)
            self._leave()

    def train(self, request: BranchRequest) -> list[Learner[Any]]:
        """``request``'s branches, trained with every other member's: waits until all
        members have handed theirs in or left. A member's second request in one round
        trains alone."""
        me = threading.get_ident()
        with self._cond:
            if self._results is not None or me in self._requests:
                return train_branches([request])[0]
            self._requests[me] = request
            self._arrived()
            self._cond.wait_for(lambda: self._results is not None)
            if self._error is not None:
                raise self._error
            assert self._results is not None
            return self._results[me]

    def _leave(self) -> None:
        with self._cond:
            if threading.get_ident() not in self._requests and self._results is None:
                self._arrived()

    def _arrived(self) -> None:
        """One member more has handed in or left (the lock held): train when all have."""
        self._waiting -= 1
        if self._waiting > 0:
            return
        keys = list(self._requests)
        try:
            trained = train_branches([self._requests[k] for k in keys])
            self._results = dict(zip(keys, trained, strict=True))
        except BaseException as error:  # every member raises it
            self._error, self._results = error, {}
        self._cond.notify_all()
