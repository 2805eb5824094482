"""A complete DQN loop written CleanRL-style over a `CurriculumEnv`.

Run: `python examples/cleanrl_dqn.py [TOTAL_STEPS]` (about 15 CPU-seconds at the default
2,000; scale `TOTAL_STEPS` and `horizon` up for real training). The rules teacher moves the
car between MountainCar environments every 500 steps, reading the evaluations reported.
Seeded throughout (the environments, the exploration and the network's initial weights),
so a second run on the same machine repeats the first exactly.
"""

import copy
import sys

import numpy as np
import torch
from torch import nn

from acl_llm.teachers import CurriculumEnv

TOTAL_STEPS, EVAL_EVERY = int(sys.argv[1]) if len(sys.argv) > 1 else 2_000, 250
env = CurriculumEnv(
    "mountain-car", teacher="rules", horizon=500, seed=0, switch="now", total_steps=TOTAL_STEPS
)
n_obs, n_actions = env.observation_space.shape[0], int(env.action_space.n)
rng = np.random.default_rng(0)
with torch.random.fork_rng():  # the initial weights from seed 0; torch's own RNG left as it was
    torch.manual_seed(0)
    q = nn.Sequential(nn.Linear(n_obs, 64), nn.ReLU(), nn.Linear(64, n_actions))
target = copy.deepcopy(q)
optimizer = torch.optim.Adam(q.parameters(), lr=1e-3)
memory: list[tuple] = []


def greedy(obs: np.ndarray) -> int:
    with torch.no_grad():
        return int(q(torch.as_tensor(obs)).argmax())


def evaluate(episodes: int = 2) -> float:
    """Greedy return on fresh copies of the environment being trained on."""
    returns = []
    for k in range(episodes):
        e = env.family.make(env.params, seed=10_000 + k)
        obs, _ = e.reset()
        done, total = False, 0.0
        while not done:
            obs, reward, term, trunc, _ = e.step(greedy(obs))
            total, done = total + float(reward), term or trunc
        returns.append(total)
    return float(np.mean(returns))


obs, info = env.reset(seed=0)
loss = float("nan")
for step in range(1, TOTAL_STEPS + 1):
    epsilon = max(0.05, 1.0 - step / 1_500)
    action = int(rng.integers(n_actions)) if rng.random() < epsilon else greedy(obs)
    next_obs, reward, term, trunc, info = env.step(action)
    memory.append((obs, action, float(reward), next_obs, float(term)))
    obs = next_obs
    if term or trunc:
        if info["decision"] == "switch":
            print(f"step {step}: the teacher moves to {env.curriculum[-1]['params']}")
        obs, info = env.reset()
    if len(memory) >= 256:
        batch = [memory[i] for i in rng.integers(len(memory), size=64)]
        o, a, r, o2, d = (
            torch.as_tensor(np.array(x), dtype=torch.float32) for x in zip(*batch, strict=True)
        )
        with torch.no_grad():
            y = r + 0.99 * (1 - d) * target(o2).max(dim=1).values
        td_loss = ((q(o).gather(1, a.long().unsqueeze(1)).squeeze(1) - y) ** 2).mean()
        optimizer.zero_grad()
        td_loss.backward()
        optimizer.step()
        loss = td_loss.item()
    if step % 250 == 0:
        target.load_state_dict(q.state_dict())
    if step % EVAL_EVERY == 0:  # what the teacher reads (without it: training episodes)
        env.report({"step": step, "eval_return_mean": evaluate(), "loss": loss, "epsilon": epsilon})

print(env.curriculum)
env.close()
