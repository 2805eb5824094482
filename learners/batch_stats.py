"""Statistics of K batched runs: training statistics since each run's last metrics row,
and the TD errors that score episodes."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .flat_mlp import StackedMLP


class UpdateStats:
    """Per run: updates, sum of losses, sum of batch-mean Q, max Q and min Q, added to by
    each update of any set of rows and read (then reset) at each run's evaluation."""

    def __init__(self, k: int) -> None:
        self.n = np.zeros(k, dtype=np.int64)
        self.loss = np.zeros(k)
        self.q = np.zeros(k)
        self.q_max = np.full(k, -np.inf)
        self.q_min = np.full(k, np.inf)

    def add(self, sel: np.ndarray | slice, loss: np.ndarray, qa: np.ndarray) -> None:
        """One update of the rows ``sel``: their losses and Q(s, a) ``(n, B)``."""
        self.n[sel] += 1
        self.loss[sel] += loss
        self.q[sel] += qa.mean(axis=1)
        self.q_max[sel] = np.maximum(self.q_max[sel], qa.max(axis=1))
        self.q_min[sel] = np.minimum(self.q_min[sel], qa.min(axis=1))

    def take(self, row: int) -> tuple[float, float, float, float]:
        """Run ``row``'s (mean loss, mean Q, max Q, min Q) since the last take (NaNs
        without updates), and a fresh start."""
        n = self.n[row]
        nan = float("nan")
        stats = (
            (self.loss[row] / n, self.q[row] / n, self.q_max[row], self.q_min[row])
            if n
            else (nan, nan, nan, nan)
        )
        self.set(row, (0, 0.0, 0.0, -np.inf, np.inf))
        return stats

    def get(self, row: int) -> tuple[int, float, float, float, float]:
        """Run ``row``'s running sums, as `set` takes them (a checkpoint's ``stats``)."""
        return (
            int(self.n[row]),
            float(self.loss[row]),
            float(self.q[row]),
            float(self.q_max[row]),
            float(self.q_min[row]),
        )

    def set(self, row: int, stats: Sequence[float]) -> None:
        n, loss, q, q_max, q_min = stats
        self.n[row], self.loss[row], self.q[row] = n, loss, q
        self.q_max[row], self.q_min[row] = q_max, q_min


def td_errors(
    mlp: StackedMLP,
    online: list[np.ndarray],
    target: list[np.ndarray],
    gamma: float,
    q: np.ndarray,
    actions: np.ndarray,
    reward: np.ndarray,
    next_obs: np.ndarray,
    term: np.ndarray,
) -> np.ndarray:
    """|Double-DQN target - Q(obs, action)| of one step of n runs: ``q`` ``(n, A)`` holds
    their Q(obs), ``online`` and ``target`` their networks' layer views."""
    nxt = mlp.augment(next_obs)[:, None, :]
    q_next, _ = mlp.forward(online, nxt)
    q_tgt, _ = mlp.forward(target, nxt)
    n = np.arange(len(q))
    best = q_next[:, 0].argmax(axis=1)
    y = reward + gamma * (~term) * q_tgt[n, 0, best]
    result: np.ndarray = np.abs(y - q[n, actions])
    return result
