"""Random-action steps per second of a vectorized family against gymnasium's own env.

A developer's benchmark (not part of the installed package, not a test). The family's
vector steps K copies in one call (envs/vector.py), each copy reset when its episode
ends; gymnasium's env (``gym.make``, with its wrappers) steps one copy a call. Rounds
alternate between the contenders, so that load from elsewhere falls on each alike; the
best round counts. Run it from the repo root:

    python benchmarks/vector_steps.py                      # cart-pole vs CartPole-v1
    python benchmarks/vector_steps.py --env mountain-car --gym MountainCar-v0 --ks 1,16
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable

import gymnasium as gym
import numpy as np

from acl_llm.envs import get_family
from acl_llm.envs.vector import VectorSlot, gather


def vector_stepper(env: str, k: int, seed: int) -> Callable[[int], int]:
    """``n -> steps taken``: ``n`` calls of the family's vector of ``k`` copies."""
    family = get_family(env)
    slots = [family.make(family.default(), seed + i) for i in range(k)]
    if not all(isinstance(s, VectorSlot) for s in slots):
        raise SystemExit(f"env family {env!r} is not vectorized")
    vector = gather([s for s in slots if isinstance(s, VectorSlot)])
    for row in range(k):
        vector.reset(row)
    rng, rows = np.random.default_rng(seed), np.arange(k)

    def step(n: int) -> int:
        for _ in range(n):
            _, _, term, trunc = vector.step(rows, rng.integers(vector.action_space_n, size=k))
            for row in np.flatnonzero(term | trunc).tolist():
                vector.reset(row)
        return n * k

    return step


def gym_stepper(env_id: str, seed: int) -> Callable[[int], int]:
    """``n -> steps taken``: ``n`` steps of gymnasium's env, random actions."""
    env = gym.make(env_id)
    env.reset(seed=seed)
    env.action_space.seed(seed)

    def step(n: int) -> int:
        for _ in range(n):
            _, _, term, trunc, _ = env.step(env.action_space.sample())
            if term or trunc:
                env.reset()
        return n

    return step


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--env", default="cart-pole", help="a vectorized env family")
    parser.add_argument("--gym", default="CartPole-v1", help="gymnasium's id of the same env")
    parser.add_argument("--ks", default="1,16,256", help="copies of the vector rows")
    parser.add_argument("--steps", type=int, default=20_000, help="env steps of a round")
    parser.add_argument("--rounds", type=int, default=3)
    args = parser.parse_args()
    ks = [int(k) for k in args.ks.split(",")]
    contenders = {f"gymnasium {args.gym}, 1 env": (gym_stepper(args.gym, 0), args.steps)}
    for k in ks:
        calls = max(1, args.steps // k)
        contenders[f"{args.env} vector, K={k}"] = (vector_stepper(args.env, k, 0), calls)
    best: dict[str, float] = {}
    for _ in range(args.rounds):
        for name, (step, calls) in contenders.items():
            start = time.perf_counter()
            steps = step(calls)
            best[name] = max(best.get(name, 0.0), steps / (time.perf_counter() - start))
    base = best[next(iter(contenders))]
    for name, rate in best.items():
        print(f"{name:<36} {rate:>12,.0f} steps/s  {rate / base:7.2f} x gymnasium")


if __name__ == "__main__":
    main()
