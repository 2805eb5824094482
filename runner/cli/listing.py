"""``runner list``: the installed teachers, learners, env families and presets.

One line per entry, from the registries' entry-point metadata: a name and the first
sentence of the class's docstring, without reST or Markdown markup. The docstrings of
learners are read from their source files (`doc_of`), so listing them imports no
torch; teachers and env families are light and loaded for their decision point and
parameter bounds.
"""

from __future__ import annotations

import argparse
import ast
import importlib.util
import re
from importlib.metadata import EntryPoint
from typing import Any

from acl_llm.envs import FAMILIES
from acl_llm.runner.experiment.presets import PRESETS
from acl_llm.runner.experiment.registry import LEARNERS
from acl_llm.teachers import TEACHERS

#: ``name``, `name`, **bold**, *emphasis* -> name (the inner text is kept).
_MARKUP = re.compile(r"``(.+?)``|`(.+?)`|\*\*(.+?)\*\*|\*(\S.*?)\*")
#: The end of a sentence: a period, ! or ? before a space (or the end).
_SENTENCE_END = re.compile(r"(?<=[.!?])\s")


def add_parsers(sub: Any) -> None:
    p = sub.add_parser("list", help="installed teachers, learners, env families and presets")
    p.add_argument("--quiet", action="store_true")
    p.set_defaults(run=cmd_list, timed=False)


def summary(doc: str | None, name: str = "") -> str:
    """The first sentence of ``doc``, its markup gone (and a leading ``name:`` label)."""
    paragraph = " ".join((doc or "").strip().split("\n\n", 1)[0].split())
    text = _MARKUP.sub(lambda m: next(g for g in m.groups() if g is not None), paragraph)
    if name and text.startswith(f"{name}: "):
        text = text[len(name) + 2 :]
    sentence = _SENTENCE_END.split(text, maxsplit=1)[0]
    return sentence[:1].upper() + sentence[1:]


def doc_of(ep: EntryPoint) -> str | None:
    """The docstring of the class (or function) an entry point names, read from its
    source file without importing the module; None when the source is not at hand."""
    try:
        spec = importlib.util.find_spec(ep.module)
    except (ImportError, ValueError):
        return None
    if spec is None or not spec.origin or not spec.origin.endswith(".py"):
        return None
    with open(spec.origin, encoding="utf-8") as source:
        tree = ast.parse(source.read())
    for node in tree.body:
        if isinstance(node, ast.ClassDef | ast.FunctionDef) and node.name == ep.attr:
            return ast.get_docstring(node)
    return None


def _learner_line(name: str, ep: EntryPoint | None) -> str:
    doc = doc_of(ep) if ep is not None else None
    if doc is None:  # registered by code, or no source file: load it after all
        doc = LEARNERS.get(name).__doc__
    return f"learner  {name:<18} {summary(doc, name)}"


def listing() -> list[str]:
    """One line per installed teacher, learner, env family and preset."""
    lines = []
    for name in TEACHERS.names():
        cls = TEACHERS.get(name)
        lines.append(f"teacher  {name:<18} {cls.decides:<7} {summary(cls.__doc__, name)}")
    learners = LEARNERS.entry_points()
    lines += [_learner_line(name, learners.get(name)) for name in LEARNERS.names()]
    for name in FAMILIES.names():
        fam = FAMILIES.get(name)
        params = ", ".join(f"{s.name} {s.interval()}" for s in fam.space.specs)
        lines.append(f"env      {name:<18} {params}; solved at {fam.solved_return:g}")
    for name, values in PRESETS.items():
        env = values.get("env", "lunar-lander")
        lines.append(
            f"preset   {name:<18} {env}: P_feedback {values['steps_per_env']:,}, "
            f"N_envs {values['n_envs']}, T {values['total_steps']:,}"
        )
    return lines


def cmd_list(args: argparse.Namespace) -> int:
    print("\n".join(listing()))
    return 0
