"""The challenge benchmark's table and figure: teachers x challenges, from a sweep.

A benchmark is a sweep (`sweep.run_sweep`) whose presets are challenges
(`envs.challenge`); this module turns its result (the groups of `aggregate`, one per
teacher and preset) into a TeachMyAgent-style table: per challenge and teacher, the IQM
over seeds of the mean test return and of the share of test envs mastered, with 95 %
bootstrap intervals (`stats.iqm_interval`); rows for each teacher's Model 1, for
random order (the oracle's curriculum shuffled, its Model 2) and for uniform sampling
(``dr``). The oracle's gain over its random order is the ceiling of a greedy chunk
teacher; each teacher's own gain over its random order is reported as a share of it.
Which differences are resolved comes from the teacher-against-teacher table
(`versus`, adjusted over the whole benchmark).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from acl_llm.runner.artifacts import plots
from acl_llm.runner.artifacts.rundir import read_json, write_json
from acl_llm.runner.grid import versus
from acl_llm.runner.grid.stats import iqm_interval

ORACLE = "oracle"
#: Per-seed measures of a row: group key -> heading.
MEASURES = {"mean_return": "mean test return", "mastered_share": "share mastered"}
FIGURE = "benchmark.png"


class NoResults(RuntimeError):
    """A benchmark with no finished cell: there is no table to write."""


def _row(label: str, group: Mapping[str, Any], model: str) -> dict[str, Any]:
    return {
        "row": label,
        "seeds": len(group["seeds"]),
        **{k: iqm_interval(group[model][k]["per_seed"]) for k in MEASURES},
    }


def _gain(group: Mapping[str, Any]) -> float:
    """Model 1 - Model 2: the teacher's gain over its own random order (mean over seeds)."""
    return float(group["difference"]["mean_return"]["mean"])


def challenge_table(groups: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """The rows of one challenge (the groups of one preset)."""
    rows = [
        _row(
            g["teacher"] + (" (uniform sampling)" if g["teacher"] == versus.UNIFORM else ""),
            g,
            "model1",
        )
        for g in groups
    ]
    oracle = next((g for g in groups if g["teacher"] == ORACLE), None)
    ceiling = mdd = p = None
    if oracle is not None:
        rows.append(_row("random order (oracle's curriculum)", oracle, "model2"))
        ceiling = _gain(oracle)
        mdd = oracle.get("robust", {}).get("power", {}).get("mdd")
        p = oracle["difference"]["mean_return"].get("p_paired")
    shares = {
        g["teacher"]: (_gain(g) / ceiling if ceiling else None)
        for g in groups
        if g["teacher"] != ORACLE
    }
    return {
        "rows": rows,
        "oracle_gain": ceiling,
        "oracle_gain_mdd": mdd,
        "oracle_gain_p": p,
        "share_of_oracle_gain": shares,
    }


def tables(result: Mapping[str, Any]) -> dict[str, Any]:
    """``{"challenges": {preset: challenge_table}, "versus": ...}`` of a sweep's result
    (and its ``parts`` when it is `merge`'s)."""
    by_preset: dict[str, list[Mapping[str, Any]]] = {}
    for g in result["groups"]:
        by_preset.setdefault(g["config"]["preset"], []).append(g)
    block = versus.study_block(result["groups"]).get("versus")
    parts = {"parts": result["parts"]} if "parts" in result else {}
    return {
        "challenges": {p: challenge_table(gs) for p, gs in by_preset.items()},
        "versus": block,
        **parts,
    }


def merge(paths: Sequence[Path]) -> dict[str, Any]:
    """One benchmark from the study.json files of its parts (a benchmark run in pieces,
    each holding challenges of its own): their groups together, so the teacher-against-
    teacher table is adjusted over every challenge, and ``parts``, what each piece ran.
    A part holding no group (no cell of it finished) and a challenge that two parts both
    hold are refused (ValueError)."""
    groups: list[dict[str, Any]] = []
    parts: list[dict[str, Any]] = []
    owner: dict[str, str] = {}
    machine = None
    for path in paths:
        study = read_json(Path(path))
        if not parts:  # the machine of the first part
            machine = study.get("machine")
        if not study["groups"]:
            raise ValueError(f"{path} holds no groups: no cell of that part finished")
        presets = sorted({g["config"]["preset"] for g in study["groups"]})
        for preset in presets:
            if preset in owner:
                raise ValueError(f"{path}: challenge {preset} is in {owner[preset]} too")
            owner[preset] = str(path)
        groups += study["groups"]
        keys = ("command", "cells", "wall_seconds")
        parts.append({"study": str(path), "presets": presets, **{k: study.get(k) for k in keys}})
    return {"machine": machine, "groups": groups, "parts": parts}


def _cell(stat: Mapping[str, Any], fmt: str) -> str:
    text = fmt.format(stat["iqm"])
    if stat.get("ci95"):
        text += " [" + ", ".join(fmt.format(x) for x in stat["ci95"]) + "]"
    return text


def _ceiling_line(table: Mapping[str, Any]) -> str:
    """The oracle's gain over its random order, with its paired p and MDD; the teachers'
    shares of it only when the gain is at least its MDD (a ceiling within its own noise
    makes every ratio to it noise)."""
    gain, mdd, p = table["oracle_gain"], table.get("oracle_gain_mdd"), table.get("oracle_gain_p")
    text = f"Oracle's gain over its random order: {gain:+.1f}"
    notes = [f"paired p {p:.2g}"] if p is not None else []
    notes += [f"MDD {mdd:.1f}"] if mdd else []
    if notes:
        text += f" ({', '.join(notes)})"
    if mdd is not None and abs(gain) < mdd:
        return text + "; below its MDD, so no share of it is given."
    shares = ", ".join(
        f"{t} {'n/a' if s is None else f'{s:+.2f}'}"
        for t, s in table["share_of_oracle_gain"].items()
    )
    return text + f"; shares: {shares}."


def markdown(bench: Mapping[str, Any], command: str | None = None) -> str:
    """benchmark.md: a table per challenge, the oracle's ceiling, the resolved effects."""
    lines = ["# Challenge benchmark", ""]
    if command:
        lines += [f"Command: `{command}`", ""]
    lines += [
        "IQM over seeds (interquartile mean) with its 95 % percentile bootstrap interval. "
        "Random order: the oracle's own curriculum shuffled (its Model 2). Share of the "
        "oracle's gain: a teacher's gain over its own random order divided by the "
        "oracle's gain over its random order.",
        "",
    ]
    for preset, table in bench["challenges"].items():
        lines += [
            f"## `{preset}`",
            "",
            "| row | seeds | IQM mean test return | IQM share mastered |",
            "|---|---:|---:|---:|",
        ]
        for r in table["rows"]:
            lines.append(
                f"| {r['row']} | {r['seeds']} | {_cell(r['mean_return'], '{:.1f}')} | "
                f"{_cell(r['mastered_share'], '{:.2f}')} |"
            )
        if table["oracle_gain"] is not None:
            lines += ["", _ceiling_line(table)]
        lines.append("")
    for part in bench.get("parts", []):
        wall = part["wall_seconds"]
        lines.append(
            f"- part `{part['study']}` ({', '.join(part['presets'])}): "
            f"`{part['command']}`, {part['cells']} cells"
            + (f", {wall:.0f} s of wall time in its last invocation" if wall is not None else "")
        )
    if bench.get("parts"):
        lines.append("")
    block = bench.get("versus")
    if block:
        resolved = [r for r in block["rows"] if r["resolved"]]
        mdds = [r["robust"]["power"]["mdd"] for r in block["rows"]]
        known = [m for m in mdds if m is not None]
        lines += [
            "## Resolved differences",
            "",
            f"Over the {block['tests']} paired comparisons of the study files' "
            f"teacher-against-teacher table (adjusted together, {block['adjustment']}, "
            f"alpha {block['alpha']:g}): "
            + (
                ", ".join(
                    f"{r['teacher']} vs {r['against']} ({r['difference']['mean']:+.1f})"
                    for r in resolved
                )
                if resolved
                else "none is resolved"
            )
            + (
                f". Minimum detectable differences: {min(known):.1f} to {max(known):.1f}."
                if known
                else "."
            ),
            "",
        ]
    lines += [f"![benchmark]({FIGURE})", ""]
    return "\n".join(lines)


def panel_titles(presets: Sequence[str]) -> dict[str, str]:
    """Each preset's panel title: its name without the words every preset begins with
    (``mountain-car-rugged`` -> ``rugged`` among MountainCar challenges only)."""
    words = [p.split("-") for p in presets]
    common = 0
    while words and all(len(w) > common + 1 and w[common] == words[0][common] for w in words):
        common += 1
    return {p: "-".join(w[common:]) for p, w in zip(presets, words, strict=True)}


def figure(bench: Mapping[str, Any]) -> Any:
    """One panel per challenge: each row's IQM mean test return with its interval."""
    items = list(bench["challenges"].items())
    titles = panel_titles([preset for preset, _ in items])
    fig, axes = plt.subplots(1, len(items), figsize=(3.2 * len(items), 3.6), squeeze=False)
    for ax, (preset, table) in zip(axes[0], items, strict=True):
        rows = table["rows"]
        iqm = np.array([r["mean_return"]["iqm"] for r in rows])
        lo = np.array(
            [(r["mean_return"]["ci95"] or [v, v])[0] for r, v in zip(rows, iqm, strict=True)]
        )
        hi = np.array(
            [(r["mean_return"]["ci95"] or [v, v])[1] for r, v in zip(rows, iqm, strict=True)]
        )
        y = np.arange(len(rows))
        ax.errorbar(iqm, y, xerr=[iqm - lo, hi - iqm], fmt="o", capsize=3)
        ax.set_yticks(y, [r["row"].split(" (")[0] for r in rows], fontsize=7)
        ax.invert_yaxis()
        ax.set_title(titles[preset], fontsize=9)
        ax.set_xlabel("IQM mean test return", fontsize=8)
    fig.tight_layout()
    return fig


def write(out: Path, result: Mapping[str, Any], command: str | None = None) -> dict[str, Any]:
    """benchmark.json, benchmark.md and benchmark.png in ``out``; `NoResults` (nothing
    written) when ``result`` holds no group: no cell finished."""
    if not result["groups"]:
        raise NoResults("no cell finished, so there is no benchmark table to write")
    bench = tables(result)
    write_json(out / "benchmark.json", bench)
    (out / "benchmark.md").write_text(markdown(bench, command))
    plots.save(figure(bench), out / FIGURE)
    return bench
