"""Progress text with a fake clock: teacher waits shown, and left out of rate and ETA."""

import io

import pytest

from acl_llm.runner.experiment.progress import CellBar, TeacherWaits, TrainBar


class Clock:
    def __init__(self) -> None:
        self.now = 1000.0

    def __call__(self) -> float:
        return self.now


def bar(clock: Clock, **kw) -> TrainBar:
    return TrainBar(
        total=1000,
        desc="model1 (llm)",
        unit="step",
        file=io.StringIO(),
        mininterval=0,
        clock=clock,
        **kw,
    )


def test_the_postfix_says_what_the_run_waits_for_and_for_how_long():
    clock = Clock()
    b = bar(clock)
    b.update(100)
    b.show(env=0, ret="-120")
    assert b.postfix == "env=0, ret=-120"
    b.waits.start(0, "llm")
    clock.now += 12.4
    b.tick()  # what the ticker thread does every second
    assert b.postfix == "env=0, ret=-120, waiting for llm (12 s)"
    assert "waiting for llm (12 s)" in str(b)
    clock.now += 1
    b.tick()
    assert b.postfix.endswith("waiting for llm (13 s)")
    assert b.waits.stop(0) == pytest.approx(13.4)
    b.tick()
    assert b.postfix == "env=0, ret=-120, teacher wait 13 s"
    assert b.final_line() == "model1 (llm): 100 steps, training 0 s, waiting for teachers 13 s"


def test_rate_and_eta_count_training_time_only():
    clock = Clock()
    b = bar(clock)
    clock.now += 10
    b.update(100)  # 100 steps in 10 s of training
    b.waits.start(0, "llm")
    clock.now += 50  # a long LLM call
    b.waits.stop(0)
    assert b.train_seconds() == pytest.approx(10)
    assert b.format_dict["rate"] == pytest.approx(10)
    text = str(b)
    assert "10.00step/s" in text and "<01:30" in text  # 900 steps left at 10 steps/s
    clock.now += 10
    b.update(100)
    assert b.format_dict["rate"] == pytest.approx(10)
    assert "<01:20" in str(b)


def test_waits_of_runs_asked_together_count_once_in_the_total():
    clock = Clock()
    waits = TeacherWaits(clock)
    waits.start(0, "llm")
    clock.now += 2
    waits.start(1, "llm")
    assert waits.waiting() == "waiting for llm x 2 (2 s)"
    clock.now += 3
    assert waits.stop(0) == pytest.approx(5)
    clock.now += 1
    assert waits.stop(1) == pytest.approx(4)
    assert waits.per_run == {0: pytest.approx(5), 1: pytest.approx(4)}
    assert waits.total() == pytest.approx(6)  # wall time during which some run waited
    assert waits.waiting() is None


def test_the_overall_bar_counts_cells_done_and_failed_with_an_eta():
    clock = Clock()
    cells = CellBar(6, reused=1, desc="study", clock=clock, file=io.StringIO())
    clock.now += 60
    cells.finished()
    clock.now += 60
    cells.finished(failed=True)
    assert cells.bar.postfix == "done 1, failed 1, reused 1"
    text = cells.text()
    assert "3/6" in text and "<03:00" in text  # 2 runs in 120 s: 3 left, 60 s each
    cells.close()


def test_the_first_slow_answer_says_its_pace_over_the_runs_decisions(caplog, tmp_path):
    import logging
    from types import SimpleNamespace

    from acl_llm.runner.experiment.progress import Watch

    clock = Clock()
    run = SimpleNamespace(
        teacher=SimpleNamespace(decides="chunk"), total_steps=50_000, steps_per_env=2_500
    )
    watch = Watch(bar(clock), 0, "llm", run, tmp_path / "metrics.jsonl")  # type: ignore[arg-type]

    def answer(seconds: float):
        def ask():
            clock.now += seconds
            return "params"

        return watch._timed(ask)

    with caplog.at_level(logging.INFO, logger="acl_llm.runner.experiment.progress"):
        assert answer(12.0)() == "params"
        answer(30.0)()  # once only
    (said,) = [r.getMessage() for r in caplog.records]
    assert said == (
        "llm answered its first decision in 12.0 s: at that pace its 20 decisions add "
        "about 4 min of waiting"
    )
