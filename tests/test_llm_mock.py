"""The offline mock reads the requests' data blocks, never the templates' prose: a user
prompt set with other wording leaves its decisions as they were, and a request whose
blocks are missing or broken is an error that says so."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest

from acl_llm.envs import get_family
from acl_llm.teachers.llm import feedback as feedback_module
from acl_llm.teachers.llm.client import ClientSettings, LLMClient, load_litellm
from acl_llm.teachers.llm.datablock import (
    DataBlockError,
    ReportBlock,
    TaskBlock,
    read_block,
    strip_blocks,
)
from acl_llm.teachers.llm.feedback import FeedbackOptions
from acl_llm.teachers.llm.mock import MOCK_RULES, mock_answer
from acl_llm.teachers.llm.probe_suite import build_suite
from acl_llm.teachers.llm.prompts import PromptBuilder, PromptSet
from acl_llm.teachers.rules import RuleConfig

LUNAR = get_family("lunar-lander")
CASES = build_suite(LUNAR, 0)


def chars(messages):
    return sum(len(m["content"]) for m in messages) // 4


def builder(prompts, answer):
    return PromptBuilder(LUNAR, prompts, FeedbackOptions(), 10_000, chars, answer=answer)


def conversations(prompts, answer):
    b = builder(prompts, answer)
    return [
        b.initial_messages() if case.feedback is None else b.next_messages(case.feedback)
        for case in CASES
    ]


#: Wording a user may change: headings, labels, the moves tips' phrasing.
REWORDED = {
    "policy_feedback": [
        ("## Training report", "## Progress so far"),
        ("Current parameters:", "Now:"),
    ],
    "initial_system": [("## What you set", "## Your knobs")],
    "code_output_moves": [('"move": one of', '"move": pick from')],
}


def test_reworded_templates_and_columns_leave_the_decisions_as_they_were(monkeypatch):
    shipped = PromptSet.load()
    texts = dict(shipped.texts)
    for name, changes in REWORDED.items():
        for old, new in changes:
            assert old in texts[name]
            texts[name] = texts[name].replace(old, new)
    reworded = PromptSet.from_texts(texts, "reworded")
    for answer in ("params", "moves"):
        before = {
            behaviour: [mock_answer(m, behaviour) for m in conversations(shipped, answer)]
            for behaviour in ("rules", "constant")
        }
        retitled = tuple(
            ("mean greedy return" if title == "eval return" else title, key)
            for title, key in feedback_module.SERIES
        )
        with monkeypatch.context() as patch:
            patch.setattr(feedback_module, "SERIES", retitled)
            talks = conversations(reworded, answer)
            after = {
                behaviour: [mock_answer(m, behaviour) for m in talks]
                for behaviour in ("rules", "constant")
            }
        users = "".join(m[1]["content"] for m in talks)
        assert "Current parameters:" not in users and "| eval return |" not in users
        assert "| mean greedy return |" in users
        assert after == before
        verdicts = {verdict for _, verdict in before["rules"]}
        assert {"initial", "keep", "harder", "easier"} <= verdicts  # every rule was used


def test_the_report_block_restates_the_table_the_prompt_shows():
    fb = next(c.feedback for c in CASES if c.feedback and len(c.feedback.current_rows()) > 8)
    system, user = builder(PromptSet.load(), "params").next_messages(fb)
    report = read_block(user["content"], ReportBlock)
    table = re.findall(r"^\| \d+ \| (\S+) \|", user["content"], re.MULTILINE)
    assert report.eval_return == [float(cell) for cell in table]
    assert report.current == fb.params.as_dict()
    task = read_block(system["content"], TaskBlock)
    assert task.answer == "params" and list(task.space) == LUNAR.space.names
    assert task.param_space().bounds()[0].tolist() == LUNAR.space.bounds()[0].tolist()
    assert strip_blocks(user["content"]).count("acl-llm:") == 0


def test_the_mock_applies_the_rules_teachers_own_settings():
    defaults = RuleConfig()
    for name in ("start_level", "harder_step", "easier_step", "window", "converge_tol"):
        assert getattr(MOCK_RULES, name) == getattr(defaults, name)
    assert (MOCK_RULES.high_return, MOCK_RULES.low_return) == (
        LUNAR.solved_return,
        LUNAR.low_return,
    )
    first = mock_answer(conversations(PromptSet.load(), "params")[0])[0]
    assert LUNAR.space.difficulty(LUNAR.params(first)) == pytest.approx(
        np.full(3, defaults.start_level), abs=1e-3
    )


def _with_block(messages, index, kind, text):
    """``messages`` with the ``kind`` block of message ``index`` replaced by ``text``."""
    changed = [dict(m) for m in messages]
    pattern = r"<!-- acl-llm:" + kind + r" [^\n]*? -->"
    changed[index]["content"] = re.sub(pattern, text, changed[index]["content"])
    return changed


@pytest.mark.parametrize(
    ("index", "kind", "text", "message"),
    [
        (0, "task", "", "the system message: it holds no acl-llm:task block"),
        (1, "report", "", "the user message: it holds no acl-llm:report block"),
        (1, "report", "<!-- acl-llm:report {not json -->", "block is not valid JSON"),
        (
            1,
            "report",
            '<!-- acl-llm:report {"current": null, "eval_return": "high"} -->',
            "report block is malformed: eval_return: Input should be a valid list",
        ),
        (
            0,
            "task",
            '<!-- acl-llm:task {"answer": "params", "space": {}} -->',
            "task block is malformed: space",
        ),
        (
            1,
            "report",
            '<!-- acl-llm:report {"current":null,"eval_return":[]} -->\n'
            '<!-- acl-llm:report {"current":null,"eval_return":[]} -->',
            "it holds 2 acl-llm:report blocks, not one",
        ),
    ],
)
def test_a_missing_or_broken_block_is_an_error_that_says_so(index, kind, text, message):
    fb = next(c.feedback for c in CASES if c.feedback is not None)
    messages = builder(PromptSet.load(), "params").next_messages(fb)
    assert mock_answer(messages)[1] in ("keep", "harder", "easier")
    with pytest.raises(DataBlockError, match=re.escape(message)):
        mock_answer(_with_block(messages, index, kind, text))


def test_the_mock_model_answers_an_unreadable_request_in_words():
    load_litellm()
    client = LLMClient(ClientSettings(model="mock/rules"), rng=np.random.default_rng(0))
    text = client.complete([{"role": "user", "content": "Which environment next?"}]).text
    assert text.startswith("I cannot read this request: the conversation holds no system")
    with pytest.raises(ValueError):
        json.loads(text)
