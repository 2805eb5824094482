"""One curriculum for many worker processes: SB3 PPO on 4 `SubprocVecEnv` workers.

Run: `python examples/shared_workers.py [TOTAL_STEPS]` (needs the `sb3` extra:
`pip install 'acl-llm[sb3]'`). ALP-GMM lives in this process, in a `SharedCurriculum`;
each worker's env asks it for the next MountainCar parameters at every reset and reports
every episode it ends, so the teacher sees the episodes of all four workers and the
curriculum is one list, each entry naming the worker it was proposed for. The same
factories build a gymnasium `AsyncVectorEnv([shared.env_fn(i) for i in range(4)])`.
"""

from __future__ import annotations

import sys

from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import SubprocVecEnv

from acl_llm.teachers import SharedCurriculum


def main(total_steps: int) -> tuple[list[dict[str, object]], dict[int, int], int]:
    """Train; the curriculum, the episodes of each worker, and the steps trained."""
    with SharedCurriculum("mountain-car", teacher="alp-gmm", seed=0) as shared:
        envs = SubprocVecEnv([shared.env_fn(i) for i in range(4)])
        model = PPO("MlpPolicy", envs, n_steps=256, batch_size=256, n_epochs=4, seed=0)
        model.learn(total_timesteps=total_steps)
        envs.close()  # the workers close their envs; the curriculum stays readable
        curriculum, episodes = shared.curriculum, shared.episodes
    # leaving the `with` closed the shared curriculum (its threads)

    print(f"trained {model.num_timesteps} steps; {len(curriculum)} environments in one curriculum")
    for worker, n in episodes.items():
        mine = [e for e in curriculum if e["worker"] == worker]
        print(f"  worker {worker}: {n} episodes, {len(mine)} environments proposed for it")
    print(f"  the last: {curriculum[-1]['params']} (worker {curriculum[-1]['worker']})")
    return curriculum, episodes, model.num_timesteps


if __name__ == "__main__":
    curriculum, episodes, steps = main(int(sys.argv[1]) if len(sys.argv) > 1 else 20_000)
