"""The LLM teacher through litellm: prompts, policy feedback, validated answers, offline
mocks, transcript record and replay.

Importing this package does not import litellm (`client.load_litellm` does, on first
use), but it sets ``LITELLM_LOCAL_MODEL_COST_MAP=True`` unless the environment already
sets it, so that whichever module imports litellm first, litellm reads its bundled
price list instead of fetching one.
"""

import os

os.environ.setdefault("LITELLM_LOCAL_MODEL_COST_MAP", "True")

from .config import LOCAL_MODEL, LOCAL_SETTINGS, TOKEN_BUDGET, LLMConfig
from .teacher import LLMTeacher

__all__ = ["LOCAL_MODEL", "LOCAL_SETTINGS", "TOKEN_BUDGET", "LLMConfig", "LLMTeacher"]
