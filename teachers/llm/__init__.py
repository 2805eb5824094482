"""The LLM teacher through litellm: prompts, policy feedback, validated answers, offline
mocks, transcript record and replay.

Importing this package does not import litellm; `client.load_litellm` does, on first use.
"""

from .teacher import TOKEN_BUDGET, LLMConfig, LLMTeacher

__all__ = ["TOKEN_BUDGET", "LLMConfig", "LLMTeacher"]
