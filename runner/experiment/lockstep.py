"""Many runs advanced together: batched training, concurrent teacher decisions.

Each run is a `CurriculumRun.plan`, a generator that asks either to train its learner
(a `TrainJob`) or to hear from its teacher (`TeacherCall`). `run_together` answers them
so that every run ends exactly as if it had run alone:

* when some runs wait for their teachers, all those teachers are asked at once in a
  thread pool (an LLM teacher's calls go out concurrently, not one after another);
* when every run wants training, all of them train for the shortest of the requested
  pieces through ``type(learner).train_together``: learners made by one ``for_envs``
  call (e.g. `FastDQN`) step in lock-step with batched networks; others in turn.

Teachers of chunk runs with the same settings reach their decision points at the same
steps, so they are asked together. Teachers run in threads: one must not share
mutable state with another without locking it.
"""

from __future__ import annotations

from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field, replace
from typing import Any

from acl_llm.learners import TrainJob, TrainLog
from acl_llm.runner.experiment.loop import Plan, TeacherCall


@dataclass
class _Training:
    """A `TrainJob` being answered in pieces."""

    call: TrainJob
    left: int
    log: TrainLog = field(default_factory=TrainLog)


def run_together(plans: Sequence[Plan], *, max_workers: int | None = None) -> None:
    """Drive every plan to its end, in lock-step (see the module docstring)."""
    pending: dict[int, TrainJob | TeacherCall] = {}
    training: dict[int, _Training] = {}

    def advance(i: int, answer: Any) -> None:
        try:
            pending[i] = plans[i].send(answer)
        except StopIteration:
            pending.pop(i, None)

    for i in range(len(plans)):
        advance(i, None)
    with ThreadPoolExecutor(max_workers=max_workers or max(1, len(plans))) as pool:
        while pending:
            asks = {i: r for i, r in pending.items() if isinstance(r, TeacherCall)}
            if asks:
                futures = {i: pool.submit(r.ask) for i, r in asks.items()}
                for i, future in futures.items():
                    advance(i, future.result())
                continue
            for i, request in pending.items():
                if i not in training:
                    assert isinstance(request, TrainJob)
                    training[i] = _Training(request, request.steps)
            _train_piece(training)
            for i in [i for i, t in training.items() if t.left == 0]:
                done = training.pop(i)
                done.log.steps = done.call.steps
                advance(i, done.log)


def _train_piece(training: dict[int, _Training]) -> None:
    """Train every run for the smallest number of steps any of them still needs."""
    n = min(t.left for t in training.values())
    by_class: dict[type, list[_Training]] = {}
    for t in training.values():
        by_class.setdefault(type(t.call.learner), []).append(t)
    for cls, group in by_class.items():
        jobs = [replace(t.call, steps=n) for t in group]
        for t, log in zip(group, cls.train_together(jobs), strict=True):
            t.log.rows.extend(log.rows)
            t.log.episodes.extend(log.episodes)
            t.left -= n
