"""The overhead of one shared teacher for many worker processes (`SharedCurriculum`).

Episodes per second of N gymnasium ``AsyncVectorEnv`` workers on MountainCar, random
actions, with each teacher given either as one `SharedCurriculum` (the teacher in this
process, asked at every reset and episode end of every worker) or as independent
`CurriculumEnv` copies (a teacher in each worker, seeds ``seed + i``). Shared and
independent rows alternate in rounds, so that load from elsewhere falls on both alike;
the teacher's own time per decision is the hub's (`SharedCurriculum.timing`).

Run: ``python benchmarks/shared_overhead.py [--workers 8] [--steps 3000] [--rounds 3]``
(``--steps``: vector steps a row). Prints Markdown tables (per second of wall time and
per CPU-second of this process and its workers, their start left out), the CPU and the
load.
"""

from __future__ import annotations

import argparse
import os
import time
from typing import Any

import gymnasium as gym
import numpy as np

from acl_llm.teachers import CurriculumEnv, SharedCurriculum


def cpu_seconds(pids: list[int]) -> float:
    """CPU time (user + system) of this process and of the processes ``pids``."""
    tick = os.sysconf("SC_CLK_TCK")
    total = time.process_time()
    for pid in pids:
        with open(f"/proc/{pid}/stat") as f:
            fields = f.read().rsplit(")", 1)[1].split()
        total += (int(fields[11]) + int(fields[12])) / tick
    return total


def run(envs: gym.vector.AsyncVectorEnv, steps: int, seed: int) -> tuple[int, float, float]:
    """Random actions for ``steps`` vector steps: episodes ended, seconds of wall time and
    CPU-seconds of this process and the workers (their start left out)."""
    rng = np.random.default_rng(seed)
    actions = rng.integers(3, size=(steps, envs.num_envs))
    pids = [p.pid for p in envs.processes]
    envs.reset(seed=seed)
    episodes = 0
    start, cpu = time.perf_counter(), cpu_seconds(pids)
    for t in range(steps):
        _, _, term, trunc, _ = envs.step(actions[t])
        episodes += int(np.sum(term | trunc))
    return episodes, time.perf_counter() - start, cpu_seconds(pids) - cpu


def one_row(teacher: str, shared: bool, workers: int, steps: int, seed: int) -> dict[str, Any]:
    """One measurement: episodes per second, and the hub's timing when shared."""
    if shared:
        curriculum = SharedCurriculum("mountain-car", teacher, seed=seed)
        fns: list[Any] = [curriculum.env_fn(i) for i in range(workers)]
    else:
        fns = [
            lambda i=i: CurriculumEnv("mountain-car", teacher, seed=seed + i)
            for i in range(workers)
        ]
    envs = gym.vector.AsyncVectorEnv(fns)
    try:
        episodes, seconds, cpu = run(envs, steps, seed)
    finally:
        envs.close()
    row: dict[str, Any] = {"episodes": episodes, "seconds": seconds, "cpu": cpu}
    if shared:
        row["timing"] = curriculum.timing
        curriculum.close()
    return row


def cpu() -> str:
    with open("/proc/cpuinfo") as f:
        for line in f:
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    return "unknown"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--workers", type=int, default=8)
    parser.add_argument("--steps", type=int, default=3000, help="vector steps per row")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--teachers", default="dr,alp-gmm")
    args = parser.parse_args()
    load_before = os.getloadavg()
    teachers = args.teachers.split(",")
    totals: dict[tuple[str, bool], list[dict[str, Any]]] = {}
    for r in range(args.rounds):
        for teacher in teachers:
            for shared in (r % 2 == 0, r % 2 == 1):  # alternate which goes first
                row = one_row(teacher, shared, args.workers, args.steps, seed=r)
                totals.setdefault((teacher, shared), []).append(row)
    load_after = os.getloadavg()
    print(f"CPU: {cpu()} ({os.cpu_count()} cores)")
    print(f"load average (1, 5, 15 min): before {load_before}, after {load_after}")
    print(f"{args.workers} AsyncVectorEnv workers, mountain-car, random actions, ")
    print(f"{args.steps} vector steps a row, {args.rounds} rounds\n")
    print(
        "| teacher | independent episodes/s | shared episodes/s | shared / independent "
        "| independent episodes per CPU-s | shared episodes per CPU-s | shared / independent |"
    )
    print("|---|---:|---:|---:|---:|---:|---:|")
    for teacher in teachers:
        rate, per_cpu = {}, {}
        for shared in (False, True):
            rows = totals[(teacher, shared)]
            episodes = sum(r["episodes"] for r in rows)
            rate[shared] = episodes / sum(r["seconds"] for r in rows)
            per_cpu[shared] = episodes / sum(r["cpu"] for r in rows)
        print(
            f"| `{teacher}` | {rate[False]:,.1f} | {rate[True]:,.1f} "
            f"| {rate[True] / rate[False]:.2f} | {per_cpu[False]:,.1f} | {per_cpu[True]:,.1f} "
            f"| {per_cpu[True] / per_cpu[False]:.2f} |"
        )
    print("\n| teacher | decisions | teacher's time per decision, us | hub time per request, us |")
    print("|---|---:|---:|---:|")
    for teacher in teachers:
        timing = [r["timing"] for r in totals[(teacher, True)]]
        decisions = sum(t["decisions"] for t in timing)
        per_decision = 1e6 * sum(t["decision_seconds"] for t in timing) / max(1, decisions)
        requests = sum(t["requests"] for t in timing)
        per_request = 1e6 * sum(t["busy_seconds"] for t in timing) / max(1, requests)
        print(f"| `{teacher}` | {decisions} | {per_decision:,.0f} | {per_request:,.0f} |")


if __name__ == "__main__":
    main()
