"""K preallocated ring buffers of transitions in stacked arrays, one row per run."""

from __future__ import annotations

from typing import Any

import numpy as np

_FIELDS = ("obs", "next_obs", "action", "reward", "terminated")
#: The dtypes `state_dict` gives each field (those of the memory before records).
_SAVED = {"action": np.int32}


def record_width(obs_dim: int) -> int:
    """Floats of one stored transition: obs, next obs, action, reward, terminated, padded
    to 4 or 8 floats when that is all it needs (numpy gathers 16- and 32-byte records
    in a loop of its own; other sizes one ``memmove`` each)."""
    width = 2 * obs_dim + 3
    return next((w for w in (4, 8) if width <= w), width)


class BatchReplay:
    """K independent FIFO memories of (obs, action, reward, next_obs, terminated).

    Row ``k`` is run ``k``'s memory, with its own position and size. Each transition is
    one record of float32 (`record_width`; the action as a float, exact below 2**24),
    so a sampled batch is one gather from memory, however large. Arrays are allocated
    once (pages are touched only as they fill). `sample` hands batches out in work
    arrays that its next call overwrites; with ``bias_column`` its observations carry a
    trailing 1.0, so they go straight into `StackedMLP.forward`. Bytes per transition:
    ``4 * record_width(obs_dim)``, 32 for MountainCar, about 76 MB for 1M LunarLander
    transitions.
    """

    def __init__(self, k: int, capacity: int, obs_dim: int, *, bias_column: bool = True) -> None:
        self.k, self.capacity, self.obs_dim = k, capacity, obs_dim
        self.bias_column = bias_column
        self.width = record_width(obs_dim)
        self._records = np.zeros((k, capacity, self.width), dtype=np.float32)
        self._flat = self._records.reshape(k * capacity, self.width)
        self.pos = np.zeros(k, dtype=np.int64)
        self.size = np.zeros(k, dtype=np.int64)
        self._work: dict[tuple[int, int], np.ndarray] = {}

    @property
    def obs(self) -> np.ndarray:
        return self._records[..., : self.obs_dim]

    @property
    def next_obs(self) -> np.ndarray:
        return self._records[..., self.obs_dim : 2 * self.obs_dim]

    @property
    def action(self) -> np.ndarray:
        return self._records[..., 2 * self.obs_dim]

    @property
    def reward(self) -> np.ndarray:
        return self._records[..., 2 * self.obs_dim + 1]

    @property
    def terminated(self) -> np.ndarray:
        return self._records[..., 2 * self.obs_dim + 2]

    @property
    def nbytes(self) -> int:
        return self._records.nbytes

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

        Observations may come with their bias column (``obs_dim + 1`` wide): it is dropped.
        """
        i = self.pos[rows]
        d = self.obs_dim
        rec = np.empty((len(rows), self.width), dtype=np.float32)
        rec[:, :d] = obs[:, :d]
        rec[:, d : 2 * d] = next_obs
        rec[:, 2 * d], rec[:, 2 * d + 1], rec[:, 2 * d + 2] = action, reward, term
        rec[:, 2 * d + 3 :] = 0.0
        self._records[rows, i] = rec
        self.pos[rows] = (i + 1) % self.capacity
        self.size[rows] = np.minimum(self.size[rows] + 1, self.capacity)

    def _pair_buffer(self, n: int, b: int) -> np.ndarray:
        """The work array of `sample`'s observation pairs for n runs of b samples."""
        buf = self._work.get((n, b))
        if buf is None:
            w = self.obs_dim + int(self.bias_column)
            buf = self._work[(n, b)] = np.ones((n, 2 * b, w), dtype=np.float32)
        return buf

    def sample(
        self, rows: np.ndarray, idx: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Transitions ``idx`` (``(n, B)``, one line per run of ``rows``).

        Returns ``(obs_pair, action, reward, terminated)``: ``obs_pair`` is ``(n, 2B, w)``
        with the B observations followed by the B next observations (a work array: the
        next call overwrites it); ``action`` is int64.
        """
        n, b = idx.shape
        d = self.obs_dim
        rec = np.take(self._flat, rows[:, None] * self.capacity + idx, axis=0)
        pair = self._pair_buffer(n, b)
        pair[:, :b, :d] = rec[..., :d]
        pair[:, b:, :d] = rec[..., d : 2 * d]
        return (
            pair,
            rec[..., 2 * d].astype(np.int64),
            rec[..., 2 * d + 1],
            rec[..., 2 * d + 2],
        )

    def state_dict(self, row: int) -> dict[str, Any]:
        """Run ``row``'s memory, in the format of `ReplayMemory.state_dict`."""
        n = int(self.size[row])
        state: dict[str, Any] = {"capacity": self.capacity, "pos": int(self.pos[row]), "size": n}
        for name in _FIELDS:
            state[name] = getattr(self, name)[row, :n].astype(_SAVED.get(name, np.float32))
        return state

    def load_state_dict(self, row: int, state: dict[str, Any]) -> None:
        if state["capacity"] != self.capacity:
            raise ValueError(f"memory capacity {state['capacity']} does not match {self.capacity}")
        n = int(state["size"])
        for name in _FIELDS:
            getattr(self, name)[row, :n] = state[name]
        self.pos[row], self.size[row] = int(state["pos"]), n
