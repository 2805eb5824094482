"""K preallocated ring buffers of transitions in stacked arrays, one row per run."""

from __future__ import annotations

from typing import Any

import numpy as np

_FIELDS = ("obs", "next_obs", "action", "reward", "terminated")


class BatchReplay:
    """K independent FIFO memories of (obs, action, reward, next_obs, terminated).

    Row ``k`` is run ``k``'s memory, with its own position and size. Arrays are
    allocated once (pages are touched only as they fill). With ``bias_column`` every
    stored observation carries a trailing 1.0, so sampled batches go straight into
    `StackedMLP.forward`. Bytes per transition: ``2 * (obs_dim + 1) * 4 + 12``, about
    84 MB for 1M LunarLander transitions.
    """

    def __init__(self, k: int, capacity: int, obs_dim: int, *, bias_column: bool = True) -> None:
        self.k, self.capacity, self.obs_dim = k, capacity, obs_dim
        self.bias_column = bias_column
        width = obs_dim + int(bias_column)
        # obs and next_obs side by side, so one gather fetches both.
        self._pair = np.zeros((2, k, capacity, width), dtype=np.float32)
        self._pair_flat = self._pair.reshape(2 * k * capacity, width)
        self.action = np.zeros((k, capacity), dtype=np.int32)
        self.reward = np.zeros((k, capacity), dtype=np.float32)
        self.terminated = np.zeros((k, capacity), dtype=np.float32)
        self.pos = np.zeros(k, dtype=np.int64)
        self.size = np.zeros(k, dtype=np.int64)

    @property
    def obs(self) -> np.ndarray:
        return self._pair[0, ..., : self.obs_dim]

    @property
    def next_obs(self) -> np.ndarray:
        return self._pair[1, ..., : self.obs_dim]

    @property
    def nbytes(self) -> int:
        return sum(a.nbytes for a in (self._pair, self.action, self.reward, self.terminated))

    def add(
        self,
        rows: np.ndarray,
        obs: np.ndarray,
        action: np.ndarray,
        reward: np.ndarray,
        next_obs: np.ndarray,
        term: np.ndarray,
    ) -> None:
        """One transition for each run in ``rows`` (arrays indexed like ``rows``).

        Observations may come with their bias column already (``obs_dim + 1`` wide).
        """
        i = self.pos[rows]
        d = self.obs_dim
        self._pair[0, rows, i, : obs.shape[-1]] = obs
        self._pair[1, rows, i, :d] = next_obs
        if self.bias_column:
            self._pair[:, rows, i, d] = 1.0
        self.action[rows, i] = action
        self.reward[rows, i] = reward
        self.terminated[rows, i] = term
        self.pos[rows] = (i + 1) % self.capacity
        self.size[rows] = np.minimum(self.size[rows] + 1, self.capacity)

    def sample(self, rows: np.ndarray, idx: np.ndarray) -> tuple[np.ndarray, ...]:
        """Transitions ``idx`` (``(n, B)``, one line per run of ``rows``).

        Returns ``(obs_pair, action, reward, terminated)``: ``obs_pair`` is ``(n, 2B, w)``
        with the B observations followed by the B next observations.
        """
        flat = rows[:, None] * self.capacity + idx
        pair = np.take(
            self._pair_flat, np.concatenate([flat, flat + self.k * self.capacity], axis=1), axis=0
        )
        return (
            pair,
            np.take(self.action, flat),
            np.take(self.reward, flat),
            np.take(self.terminated, flat),
        )

    def state_dict(self, row: int) -> dict[str, Any]:
        """Run ``row``'s memory, in the format of `ReplayMemory.state_dict`."""
        n = int(self.size[row])
        state: dict[str, Any] = {"capacity": self.capacity, "pos": int(self.pos[row]), "size": n}
        for name in _FIELDS:
            state[name] = getattr(self, name)[row, :n].copy()
        return state

    def load_state_dict(self, row: int, state: dict[str, Any]) -> None:
        if state["capacity"] != self.capacity:
            raise ValueError(f"memory capacity {state['capacity']} does not match {self.capacity}")
        n = int(state["size"])
        for name in _FIELDS:
            getattr(self, name)[row, :n] = state[name]
        if self.bias_column:
            self._pair[:, row, :n, self.obs_dim] = 1.0
        self.pos[row], self.size[row] = int(state["pos"]), n
