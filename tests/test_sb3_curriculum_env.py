"""SB3's own `learn()` on a `CurriculumEnv`: the callback's rows reach the teacher."""

from __future__ import annotations

import pytest

pytest.importorskip("stable_baselines3")

from stable_baselines3 import DQN, PPO

from acl_llm.learners.sb3_callback import CurriculumCallback
from acl_llm.teachers import CurriculumEnv


@pytest.mark.parametrize("algo", [PPO, DQN])
def test_sb3_learns_on_a_curriculum_env_and_its_rows_reach_the_teacher(algo):
    env = CurriculumEnv(family="mountain-car", teacher="rules", horizon=1_000, seed=0)
    extra = {"n_steps": 256, "batch_size": 64} if algo is PPO else {"learning_starts": 200}
    model = algo("MlpPolicy", env, seed=0, device="cpu", policy_kwargs={"net_arch": [16]}, **extra)
    callback = CurriculumCallback(eval_every=500, eval_episodes=1)
    model.learn(3_000, callback=callback)
    assert [r["step"] for r in callback.rows] == [500.0 * k for k in range(1, 7)]
    state = env.state_dict()
    # every row SB3 evaluated reached the teacher's feedback, tagged with its environment
    assert state["rows_source"] == "evaluation"
    seen = [{k: v for k, v in r.items() if k != "env_index"} for r in state["core"]["rows"]]
    assert repr(seen) == repr(callback.rows)  # repr: NaN (no Q values in SB3) equals NaN
    assert state["core"]["decisions"] == 3  # a decision at every horizon of 1,000 steps
    assert sum(entry["steps"] for entry in env.curriculum) >= 3_000
    env.close()
