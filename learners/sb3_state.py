"""A Stable-Baselines3 model's state as tensors and plain data, and back: no pickles.

SB3's own formats (``model.save``'s zip, ``save_replay_buffer``, a pickled rollout) hold
pickled objects, which loading a foreign file would run. Here a model is stored as what
training reads: the policy's and optimizer's ``state_dict``s, the algorithm's counters
(steps, updates, episodes, the schedules' progress), where the running episode stands
(SB3's last observation) and the replay or rollout arrays. It is restored into a model
rebuilt through SB3's constructor from the learner's config, which sets everything else.

Works on SB3 objects by attribute and imports no SB3: `sb3` loads it once SB3 is there.
"""

from __future__ import annotations

import copy
from collections import deque
from collections.abc import Sequence
from typing import Any

import numpy as np

from .serial import to_numpy

#: Counters of every SB3 algorithm that training reads (``_current_progress_remaining``
#: is the learning-rate and clip-range schedules' progress).
COUNTERS = (
    "num_timesteps",
    "_total_timesteps",
    "_num_timesteps_at_start",
    "_episode_num",
    "_n_updates",
    "_current_progress_remaining",
)
#: Where the running episode stands (None before the first step or after a reset).
LAST = ("_last_obs", "_last_episode_starts", "_last_original_obs")
#: Arrays of SB3's replay buffer (DQN) and rollout buffer (PPO).
REPLAY = ("observations", "next_observations", "actions", "rewards", "dones", "timeouts")
ROLLOUT = (
    "observations",
    "actions",
    "rewards",
    "returns",
    "episode_starts",
    "values",
    "log_probs",
    "advantages",
)


def model_state(model: Any, counters: Sequence[str] = ()) -> dict[str, Any]:
    """A copy of ``model``'s weights, optimizer, counters (`COUNTERS` and the algorithm's
    own ``counters``), last observation and episode records."""
    return copy.deepcopy(
        {
            "policy": model.policy.state_dict(),
            "optimizer": model.policy.optimizer.state_dict(),
            "counters": {k: getattr(model, k) for k in (*COUNTERS, *counters)},
            "last": {k: getattr(model, k, None) for k in LAST},
            "ep_info": list(model.ep_info_buffer or ()),
            "ep_success": list(model.ep_success_buffer or ()),
        }
    )


def set_model_state(model: Any, state: dict[str, Any], counters: Sequence[str] = ()) -> None:
    """Restore `model_state` into ``model``, built by SB3's constructor with the same
    settings (its arrays numpy or tensors). A state that does not fit raises."""
    model.policy.load_state_dict(state["policy"])
    model.policy.optimizer.load_state_dict(state["optimizer"])
    saved = state["counters"]
    for key in (*COUNTERS, *counters):
        setattr(model, key, type(getattr(model, key))(saved[key]))
    for key, value in state["last"].items():
        if key not in LAST:
            raise KeyError(f"unknown part of the model: {key!r}")
        setattr(model, key, None if value is None else np.array(to_numpy(value)))
    window = model._stats_window_size
    model.ep_info_buffer = deque(state["ep_info"], maxlen=window)
    model.ep_success_buffer = deque(state["ep_success"], maxlen=window)


def buffer_state(buffer: Any, names: Sequence[str], *, filled_only: bool) -> dict[str, Any]:
    """A copy of ``buffer``'s arrays ``names`` (only their filled rows with
    ``filled_only``) and its position."""
    n = buffer.buffer_size if buffer.full else buffer.pos
    arrays = {}
    for name in names:
        array = getattr(buffer, name)
        if array is not None:
            arrays[name] = np.array(array[:n] if filled_only else array)
    return {
        "arrays": arrays,
        "pos": int(buffer.pos),
        "full": bool(buffer.full),
        "generator_ready": bool(getattr(buffer, "generator_ready", False)),
    }


def set_buffer_state(buffer: Any, state: dict[str, Any], *, filled_only: bool) -> None:
    """Restore `buffer_state` into ``buffer`` (built with the same sizes); an array of
    another type or size raises ValueError."""
    pos, full = int(state["pos"]), bool(state["full"])
    if not 0 <= pos <= buffer.buffer_size:
        raise ValueError(f"buffer position {pos} outside 0..{buffer.buffer_size}")
    n = buffer.buffer_size if full else pos
    for name, value in state["arrays"].items():
        fresh = getattr(buffer, name, None)
        value = np.asarray(to_numpy(value))
        if not isinstance(fresh, np.ndarray) or value.dtype != fresh.dtype:
            raise ValueError(f"buffer array {name!r} of an unexpected type ({value.dtype})")
        if filled_only:
            if value.shape != fresh[:n].shape:
                raise ValueError(
                    f"buffer array {name!r} of shape {value.shape}, not {fresh[:n].shape}"
                )
            fresh[:n] = value
        else:
            if value.size != fresh.size:
                raise ValueError(f"buffer array {name!r} of {value.size} values, not {fresh.size}")
            setattr(buffer, name, value.copy())  # a rollout in SB3's flattened form keeps it
    buffer.pos, buffer.full = pos, full
    if hasattr(buffer, "generator_ready"):
        buffer.generator_ready = bool(state["generator_ready"])
