"""Made-up teacher feedback for the LLM teacher tests."""

from acl_llm.teachers import Feedback


def feedback(params, returns, env_index=0):
    """Feedback at the end of ``len(returns)`` evaluations, 500 steps apart, on one env."""
    rows = tuple(
        {
            "step": 500.0 * (i + 1),
            "env_index": float(env_index),
            "eval_return_mean": r,
            "eval_return_max": r + 5,
            "eval_return_min": r - 5,
            "eval_length_mean": 200.0,
            "loss": 2.0,
            "q_mean": -1.0,
            "q_max": 0.0,
            "q_min": -3.0,
            "epsilon": 0.3,
        }
        for i, r in enumerate(returns)
    )
    return Feedback(
        step=500 * len(returns),
        env_index=env_index,
        params=params,
        steps_in_env=500 * len(returns),
        rows=rows,
    )
