"""A round of lookahead teachers trains their branch requests in one batch."""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor

import pytest

from acl_llm.runner.experiment import branches
from acl_llm.runner.experiment.branches import BranchRequest, BranchRound, current_round


@pytest.fixture
def batches(monkeypatch):
    """`train_branches` replaced: records each call's requests, answers a request of
    steps s with one branch named ``s``; a request of steps -1 makes the call fail."""
    calls: list[list[int]] = []

    def fake(requests):
        calls.append([r.steps for r in requests])
        if any(r.steps < 0 for r in requests):
            raise ValueError("broken branch")
        return [[f"branch {r.steps}"] for r in requests]

    monkeypatch.setattr(branches, "train_branches", fake)
    return calls


def _request(steps: int) -> BranchRequest:
    return BranchRequest(learner=None, envs=(), reseeds=(), steps=steps)  # type: ignore[arg-type]


def _member(steps: int | None):
    """A teacher's ask: hands a request of ``steps`` to its round, or none (None)."""

    def ask():
        batch = current_round()
        assert batch is not None
        return "no lookahead" if steps is None else batch.train(_request(steps))

    return ask


def _ask(meeting: BranchRound, asks):
    with ThreadPoolExecutor(max_workers=len(asks)) as pool:
        futures = [pool.submit(meeting.ask, a) for a in asks]
        return [f.result(timeout=10) for f in futures]


def test_members_train_in_one_batch_and_one_may_leave_without_a_request(batches):
    answers = _ask(BranchRound(3), [_member(10), _member(None), _member(20)])
    assert answers == [["branch 10"], "no lookahead", ["branch 20"]]
    assert len(batches) == 1 and sorted(batches[0]) == [10, 20]
    assert current_round() is None  # the round is set only while a member asks


def test_a_failed_batch_reaches_every_member(batches):
    meeting = BranchRound(2)
    with ThreadPoolExecutor(max_workers=2) as pool:
        futures = [pool.submit(meeting.ask, _member(s)) for s in (5, -1)]
        for f in futures:
            with pytest.raises(ValueError, match="broken branch"):
                f.result(timeout=10)
    assert batches == [[5, -1]] or batches == [[-1, 5]]


def test_a_second_request_of_a_member_trains_alone(batches):
    def twice():
        batch = current_round()
        assert batch is not None
        return batch.train(_request(1)), batch.train(_request(2))

    assert _ask(BranchRound(1), [twice]) == [(["branch 1"], ["branch 2"])]
    assert batches == [[1], [2]]
