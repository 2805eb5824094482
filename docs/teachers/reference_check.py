"""Teachers on the synthetic student: the share of proposed tasks in the learnable region.

Run by hand (not part of the test suite), from the repository root:

    python docs/teachers/reference_check.py --teachers alp-gmm,riac,covar-gmm,adr \
        --seeds 0-4 --episodes 3000 --reference REF_DIR --out docs/teachers/comparison

Every teacher named is one of ours (`runner list`), built on the unit family of
`acl_llm.teachers.synthetic` with ``--option NAME.KEY=JSON`` settings, and driven for
``--episodes`` episodes per seed against `SyntheticStudent` (``--student KEY=JSON``
settings). With ``--reference REF_DIR`` (a directory holding TeachMyAgent's
``TeachMyAgent/teachers/algos/`` package, e.g. an export of its repository; it stays
outside this repository) the same teachers of TeachMyAgent are driven on the same
student with the same seeds, with ``--reference-option NAME.KEY=JSON`` settings. Its
imports need numpy, scipy, scikit-learn (GMM teachers) and treelib (RIAC); ``gym`` is
shimmed with gymnasium when it is not installed.

Writes ``OUT.md`` (a table per phase: mean share over seeds and its range) and
``OUT.json`` (every seed's shares), and prints the table.
"""

from __future__ import annotations

import argparse
import importlib
import json
import sys
import time
import types
from pathlib import Path
from typing import Any

import numpy as np

from acl_llm.teachers import build_teacher
from acl_llm.teachers.synthetic import (
    PHASES,
    StudentConfig,
    SyntheticStudent,
    TeacherProposer,
    drive,
    phase_shares,
    unit_family,
)

SCRIPT = "docs/teachers/reference_check.py"
#: Our name -> (TeachMyAgent module under teachers/algos, class).
REFERENCES = {
    "alp-gmm": ("alp_gmm", "ALPGMM"),
    "riac": ("riac", "RIAC"),
    "covar-gmm": ("covar_gmm", "CovarGMM"),
    "adr": ("adr", "ADR"),
}


class ReferenceProposer:
    """A TeachMyAgent teacher as a `Proposer` on the unit cube (its mins 0, maxs 1)."""

    def __init__(self, teacher: Any) -> None:
        self.teacher = teacher
        self._task: Any = None

    def propose(self) -> np.ndarray:
        self._task = self.teacher.sample_task()  # kept as sampled (float32) for its update
        return np.asarray(self._task, dtype=np.float64)

    def update(self, task: np.ndarray, episode_return: float) -> None:
        self.teacher.episodic_update(self._task, episode_return, False)


def load_reference(ref_dir: Path, name: str) -> type:
    """The class of TeachMyAgent's teacher ``name`` from ``ref_dir``."""
    try:
        importlib.import_module("gym")
    except ImportError:  # TeachMyAgent imports gym.spaces.Box only
        import gymnasium

        shim = types.ModuleType("gym")
        shim.spaces = gymnasium.spaces  # type: ignore[attr-defined]
        sys.modules["gym"] = shim
        sys.modules["gym.spaces"] = gymnasium.spaces
    if str(ref_dir) not in sys.path:
        sys.path.insert(0, str(ref_dir))
    module, cls = REFERENCES[name]
    return getattr(importlib.import_module(f"TeachMyAgent.teachers.algos.{module}"), cls)  # type: ignore[no-any-return]


def parse_options(items: list[str]) -> dict[str, dict[str, Any]]:
    """``NAME.KEY=JSON`` items -> {NAME: {KEY: value}} (a bare string when not JSON)."""
    out: dict[str, dict[str, Any]] = {}
    for item in items:
        lhs, _, raw = item.partition("=")
        name, _, key = lhs.partition(".")
        if not key or not raw:
            raise SystemExit(f"option {item!r}: expected NAME.KEY=VALUE")
        try:
            value = json.loads(raw)
        except json.JSONDecodeError:
            value = raw
        out.setdefault(name, {})[key] = value
    return out


def parse_seeds(text: str) -> list[int]:
    seeds: list[int] = []
    for part in text.split(","):
        lo, _, hi = part.partition("-")
        seeds.extend(range(int(lo), int(hi or lo) + 1))
    return seeds


def run_one(make: Any, student_cfg: StudentConfig, seed: int, episodes: int) -> np.ndarray:
    """Whether each of the ``episodes`` tasks proposed by ``make(seed)`` was in the region."""
    student = SyntheticStudent(student_cfg, seed=10_000 + seed)
    return student.inside(drive(make(seed), student, episodes))


def table(results: dict[str, dict[str, list[list[float | None]]]], phases: list[tuple]) -> str:
    head = "| teacher | " + " | ".join(f"{a}-{b}" for a, b in phases) + " |"
    lines = [head, "|---|" + "---:|" * len(phases)]
    for label, per_seed in results.items():
        cells = []
        for j in range(len(phases)):
            values = np.array([s[j] for s in per_seed["shares"] if s[j] is not None])
            if len(values) == 0:
                cells.append("")
                continue
            cells.append(f"{values.mean():.2f} ({values.min():.2f}-{values.max():.2f})")
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--teachers", default="alp-gmm", help="comma-separated, ours")
    parser.add_argument("--seeds", default="0-4")
    parser.add_argument("--episodes", type=int, default=3000)
    parser.add_argument("--dim", type=int, default=2, help="dimensions of the unit family")
    parser.add_argument("--option", action="append", default=[], help="NAME.KEY=JSON, ours")
    parser.add_argument("--student", action="append", default=[], help="KEY=JSON")
    parser.add_argument("--reference", type=Path, help="directory holding TeachMyAgent/")
    parser.add_argument("--reference-option", action="append", default=[], help="NAME.KEY=JSON")
    parser.add_argument("--out", type=Path, help="writes OUT.md and OUT.json")
    args = parser.parse_args(argv)

    family = unit_family(args.dim)
    student_values = parse_options([f"student.{s}" for s in args.student]).get("student", {})
    student_values.setdefault("region_low", [0.0] * args.dim)
    student_values.setdefault("region_high", [0.25] + [1.0] * (args.dim - 1))
    student_cfg = StudentConfig.model_validate(student_values)
    ours, theirs = parse_options(args.option), parse_options(args.reference_option)
    seeds, names = parse_seeds(args.seeds), args.teachers.split(",")
    phases = [p for p in PHASES if p[0] < args.episodes]
    results: dict[str, dict[str, Any]] = {}

    for name in names:
        runs: dict[str, Any] = {
            f"{name} (ours)": lambda s, n=name: TeacherProposer(
                build_teacher(family, n, ours.get(n, {}), s)
            )
        }
        if args.reference is not None and name in REFERENCES:
            cls = load_reference(args.reference, name)
            opts = theirs.get(name, {})
            runs[f"{name} (TeachMyAgent)"] = lambda s, c=cls, o=opts: ReferenceProposer(
                c(mins=[0.0] * args.dim, maxs=[1.0] * args.dim, seed=s + 1,
                  env_reward_lb=student_cfg.floor, env_reward_ub=student_cfg.floor
                  + student_cfg.gain, **o)
            )  # fmt: skip
        for label, make in runs.items():
            started = time.process_time()
            inside = [run_one(make, student_cfg, s, args.episodes) for s in seeds]
            results[label] = {
                "shares": [phase_shares(x, phases) for x in inside],
                "cpu_seconds": round(time.process_time() - started, 1),
            }
            print(f"{label}: {results[label]['cpu_seconds']} CPU-s", file=sys.stderr)

    text = table(results, phases)
    print(text)
    if args.out is not None:
        record = {
            "command": " ".join(
                ["python", "docs/teachers/reference_check.py", *(argv or sys.argv[1:])]
            ),
            "seeds": seeds,
            "episodes": args.episodes,
            "phases": phases,
            "student": student_cfg.model_dump(),
            "area": student_cfg.area,
            "options": ours,
            "reference_options": theirs,
            "results": results,
        }
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.with_suffix(".json").write_text(json.dumps(record, indent=1) + "\n")
        note = (
            f"Share of proposed tasks inside the learnable region (area {student_cfg.area:.2f}),"
            f" mean over seeds {args.seeds} (min-max), per phase of episodes.\n\n"
        )
        args.out.with_suffix(".md").write_text(f"`{record['command']}`\n\n" + note + text + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
