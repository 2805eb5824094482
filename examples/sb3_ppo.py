"""Stable-Baselines3 PPO on a curriculum: `CurriculumEnv` is an ordinary gymnasium env.

Run: `python examples/sb3_ppo.py [TOTAL_STEPS]` (needs the `sb3` extra:
`pip install 'acl-llm[sb3]'`). Domain randomization (`dr`) draws new MountainCar
parameters at every episode end; swap in any teacher of `runner list`.
"""

from __future__ import annotations

import sys

from stable_baselines3 import PPO

from acl_llm.teachers import CurriculumEnv

total_steps = int(sys.argv[1]) if len(sys.argv) > 1 else 20_000
env = CurriculumEnv("mountain-car", teacher="dr", horizon=2_000, seed=0)
model = PPO("MlpPolicy", env, n_steps=256, batch_size=64, seed=0, verbose=0)
model.learn(total_timesteps=total_steps)

episodes = len(env.curriculum)
print(f"trained {total_steps} steps over {episodes} environments; the last three:")
for entry in env.curriculum[-3:]:
    print(f"  {entry['params']}  ({entry['steps']} steps)")
env.close()
