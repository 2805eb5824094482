"""The hub of a `SharedCurriculum`: one `Schedule` (teacher and curriculum), many workers.

Each worker's env (`shared_env.WorkerEnv`) sends the hub short requests and waits for
each answer, so a slow teacher slows the workers and nothing queues up (at most one
request per worker is in flight). Every answer is the worker's *assignment*: the entry
it plays (index, parameters, seed), whether the curriculum is done, whether its ended
episode waits for the learner's score, and ``until``: after how many more steps it must
report, so that the steps of all workers reach a chunk teacher's horizon (or
``total_steps``) on time: its share of the steps left, and no more than the budgets of
the others leave. One worker reports exactly at the horizon, as a lone `CurriculumEnv`
decides; N workers pass it by a step each at most.

An ``"episode"`` teacher is asked at every episode end of every worker, about the entry
that worker played, and its proposal is that worker's next environment (an entry of the
curriculum naming the worker; the first environment is every worker's). A ``"chunk"``
teacher's environments are every worker's: each takes the current one at its next reset.

A teacher that raises puts the hub in a failed state: that request and every later one
is answered with the teacher's message (the workers raise it). A worker that leaves
without saying so (its process died) is dropped: its pending episode is never asked
about and its next environment, not yet played, leaves the curriculum; both are logged.
"""

from __future__ import annotations

import logging
import threading
import time
from dataclasses import dataclass
from typing import Any

from .base import TeacherError
from .curriculum_state import Schedule

log = logging.getLogger("acl_llm.teachers.shared")

Reply = dict[str, Any]
#: Requests that read (or, from the main process, change) the curriculum as a whole.
QUERIES = frozenset(
    {"curriculum", "rows", "decisions", "done", "seeds", "episodes", "workers", "state"}
    | {"summary", "timing", "report", "load"}
)


class SharedTeacherError(TeacherError):
    """The shared teacher raised; the message is the teacher's."""


@dataclass
class _Worker:
    pending: tuple[int, float, int] | None = None  # step, return, length of an ended episode


class Hub:
    """One schedule answering many workers (see the module docstring); thread-safe."""

    def __init__(self, schedule: Schedule) -> None:
        self.schedule = schedule
        self.lock = threading.Lock()
        self.workers: dict[int, _Worker] = {}
        self.owner: list[int | None] = [None]  # per entry: the worker it was proposed for
        self.assigned: dict[int, int] = {}  # an episode teacher's worker -> its entry
        self.dropped: set[int] = set()
        self.budget: dict[int, int] = {}  # the steps each worker may take before it reports
        self.episodes: dict[int, int] = {}  # ended episodes reported, per worker
        self.error: str | None = None
        self.saved: dict[int, tuple[int, float, int]] = {}  # pending episodes of a loaded state
        #: requests answered and the time spent on them; those that made a decision apart
        self.timing = {"requests": 0, "busy_seconds": 0.0, "decisions": 0, "decision_seconds": 0.0}

    # -- requests ----------------------------------------------------------------------
    def handle(self, worker: int, request: dict[str, Any]) -> Reply:
        """Answer one request of ``worker`` (``{"op": ..., ...}``); ``{"error": message}``
        once the teacher has raised, ``{"refused": message}`` for a request that cannot be."""
        with self.lock:
            if self.error is not None:
                return {"error": self.error}
            start, before = time.perf_counter(), self.schedule.core.decisions
            try:
                return self._handle(worker, request)
            except _Refused as exc:
                return {"refused": str(exc)}
            except Exception as exc:
                self.error = f"{type(exc).__name__}: {exc}"
                log.error(
                    "the shared teacher failed (worker %d, %s): %s", worker, request["op"], exc
                )
                return {"error": self.error}
            finally:
                spent = time.perf_counter() - start
                self.timing["requests"] += 1
                self.timing["busy_seconds"] += spent
                if self.schedule.core.decisions != before:
                    self.timing["decisions"] += 1
                    self.timing["decision_seconds"] += spent

    def _handle(self, worker: int, request: dict[str, Any]) -> Reply:
        op = request["op"]
        if op == "hello":
            return self._hello(worker, bool(request.get("replace", False)))
        if op == "bye":  # with the steps of the episode it was in, as a lone env counts them
            if worker in self.workers and request.get("steps"):
                self.schedule.count(int(request["playing"]), int(request["steps"]))
            self.leave(worker, clean=True)
            return {}
        if op in QUERIES:
            return {"value": self.query(op, request)}
        if worker not in self.workers:
            raise _Refused(f"worker {worker} is not connected")
        s = self.schedule
        if op == "sync":
            s.count(int(request["playing"]), int(request["steps"]))
            if request.get("ended"):
                self._ended(worker, int(request["playing"]), request["ret"], request["length"])
            s.after_steps()
            s.end_by_total()
        elif op == "reset":
            if request["steps"]:  # the steps of an episode the loop cut
                s.count(int(request["playing"]), int(request["steps"]))
                s.after_steps()
                s.end_by_total()
            self._decide(worker, None)
        elif op == "score":
            self._decide(worker, request["score"])
        elif op == "row":  # worker 0's report
            s.count(int(request["playing"]), int(request["steps"]))
            s.report(request["row"])
        else:
            raise _Refused(f"unknown request {op!r}")
        return self.assignment(worker)

    def _hello(self, worker: int, replace: bool) -> Reply:
        if worker in self.workers:
            if not replace:
                raise _Refused(f"worker {worker} is connected already (one env per worker index)")
            self.leave(worker, clean=False)
        self.workers[worker] = _Worker(self.saved.pop(worker, None))
        if self.schedule.decides == "episode":
            self.assigned.setdefault(worker, 0)
        s = self.schedule
        return {
            **self.assignment(worker),
            "decides": s.decides,
            "needs_score": s.core.teacher.needs_score(),
            "switch": s.switch,
        }

    def _ended(self, worker: int, playing: int, ret: float, length: int) -> None:
        s = self.schedule
        self.episodes[worker] = self.episodes.get(worker, 0) + 1
        s.episode_row(playing, float(ret), int(length))
        if s.decides == "episode" and not s.done:
            self.workers[worker].pending = (s.steps, float(ret), int(length))
            if not s.core.teacher.needs_score():
                self._decide(worker, None)

    def _decide(self, worker: int, score: float | None) -> None:
        """Ask the episode teacher about ``worker``'s ended episode (if one waits)."""
        state = self.workers[worker]
        if state.pending is None:
            return
        (step, ret, length), state.pending = state.pending, None
        s = self.schedule
        played = self.assigned[worker]
        before = len(s.core.entries)
        score = None if score is None else float(score)
        entry = s.episode_decision(step, ret, length, score, played)
        if len(s.core.entries) > before:
            self._owners()[-1] = worker
        self.assigned[worker] = entry

    def _owners(self) -> list[int | None]:
        """``owner`` as long as the curriculum (a chunk teacher's entries: None)."""
        missing = len(self.schedule.core.entries) - len(self.owner)
        self.owner.extend([None] * missing)
        return self.owner

    def assignment(self, worker: int) -> Reply:
        """What ``worker`` plays, whether the curriculum is done, when to report next."""
        s = self.schedule
        index = self.assigned[worker] if s.decides == "episode" else s.core.index
        return {
            "index": index,
            "params": s.core.entries[index].params.as_dict(),
            "seed": s.seeds[index],
            "done": s.done,
            "until": self._until(worker),
            "pending": self.workers[worker].pending is not None,
        }

    def _until(self, worker: int) -> int | None:
        """Steps ``worker`` may take before it reports: its share of the steps left to the
        horizon (or ``total_steps``), and no more than the others' budgets leave, so that
        all of them together do not pass it (by more than a step each)."""
        s = self.schedule
        if s.done:
            return None
        if s.decides == "chunk":
            left = s.chunk_end - s.steps
        elif s.total_steps is not None:
            left = s.total_steps - s.steps
        else:
            return None
        others = sum(b for w, b in self.budget.items() if w != worker)
        budget = max(1, min(left // max(1, len(self.workers)), left - others))
        self.budget[worker] = budget
        return budget

    def leave(self, worker: int, clean: bool) -> None:
        """``worker`` is gone: it closed its env (``clean``: its next environment and an
        episode waiting for its score wait for it to come back), or its connection broke
        (both are dropped, and logged)."""
        state = self.workers.pop(worker, None)
        self.budget.pop(worker, None)
        if state is None:
            return
        if clean:
            if state.pending is not None:
                self.saved[worker] = state.pending
            log.info("worker %d closed its env", worker)
            return
        entry = self.assigned.pop(worker, None)
        core = self.schedule.core
        unplayed = entry is not None and self._owners()[entry] == worker
        unplayed = unplayed and entry is not None and core.entries[entry].steps == 0
        if unplayed and entry is not None:
            self.dropped.add(entry)
        lost = [
            *(["its ended episode, never given to the teacher, dropped"] * bool(state.pending)),
            *([f"its next environment (entry {entry}), never played, dropped"] * unplayed),
        ]
        log.warning(
            "worker %d left without closing its env (its process died?): %s; its steps since "
            "its last report are not counted",
            worker,
            ", ".join(lost) or "nothing was pending",
        )

    # -- the curriculum ----------------------------------------------------------------
    def query(self, op: str, request: dict[str, Any]) -> Any:
        """One of `QUERIES`: a view of the curriculum, or (``load``, ``report``) a change
        made by the main process."""
        s = self.schedule
        if op == "report":
            try:
                s.report(request["row"])
            except (TypeError, ValueError) as exc:
                raise _Refused(f"a metrics row holds numbers only: {exc}") from None
            return None
        if op == "load":
            self.load_state_dict(request["state"])
            return None
        views = {
            "curriculum": self.curriculum,
            "rows": lambda: list(s.core.rows),
            "decisions": lambda: s.core.decisions,
            "done": lambda: s.done,
            "seeds": lambda: list(s.seeds),
            "episodes": lambda: dict(sorted(self.episodes.items())),
            "workers": lambda: sorted(self.workers),
            "state": self.state_dict,
            "summary": s.core.teacher.summary,
            "timing": lambda: dict(self.timing),
        }
        return views[op]()

    def curriculum(self) -> list[dict[str, object]]:
        """``{"params", "steps", "worker"}`` per environment (``worker``: the one an
        episode teacher proposed it for; None for every worker's)."""
        s = self.schedule
        out = [
            {**e.to_json(), "worker": owner}
            for k, (e, owner) in enumerate(zip(s.core.entries, self._owners(), strict=True))
            if k not in self.dropped
        ]
        if s.done:  # proposals decided after the last step: never played
            out = [e for e in out if e["steps"] != 0 or e["worker"] is None]
            if len(out) > 1 and out[-1]["steps"] == 0:
                out = out[:-1]
        return out

    def state_dict(self) -> dict[str, Any]:
        return {
            **self.schedule.state_dict(),
            "owner": list(self._owners()),
            "dropped": sorted(self.dropped),
            "assigned": {str(w): e for w, e in sorted(self.assigned.items())},
            "pending": {
                str(w): list(p)
                for w, p in sorted(
                    {**self.saved, **{w: st.pending for w, st in self.workers.items()}}.items()
                )
                if p is not None
            },
            "episodes": {str(w): n for w, n in sorted(self.episodes.items())},
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        if self.workers:
            raise _Refused(
                f"load the state before any worker connects ({len(self.workers)} connected)"
            )
        self.schedule.load_state_dict(state)
        self.owner = list(state["owner"])
        self.dropped = set(state["dropped"])
        self.assigned = {int(w): int(e) for w, e in state["assigned"].items()}
        self.episodes = {int(w): int(n) for w, n in state["episodes"].items()}
        self.saved = {
            int(w): (int(p[0]), float(p[1]), int(p[2])) for w, p in state["pending"].items()
        }


class _Refused(ValueError):
    """A request the hub cannot answer (not the teacher's fault)."""
