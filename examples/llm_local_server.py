"""The LLM teacher against a local OpenAI-compatible server (llama.cpp, vLLM, LM Studio,
Ollama's /v1), inside your own training loop.

Run: `python examples/llm_local_server.py --api-base http://127.0.0.1:8080/v1 --model openai/NAME`
(first check the model with `runner probe --model openai/NAME --api-base ...`). Against
llama.cpp's server add `--response-format json_object_schema`: under plain `json_object`
it holds the answer to any JSON object (a small model then answers `{}` at every
decision), while this form hands it the answer's schema, the moves' enum included. Every
exchange goes to `TRANSCRIPT_DIR/transcript.jsonl`, so the run can be replayed offline with
`--teacher replay`. Random actions stand in for a learner; put your own loop here.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path
from typing import get_args

from acl_llm.envs import get_family
from acl_llm.teachers import CurriculumEnv, build_teacher
from acl_llm.teachers.llm.config import ResponseFormat

parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
parser.add_argument("--api-base", required=True, help="the server's URL, ending in /v1")
parser.add_argument("--model", default="openai/local", help="litellm model string")
parser.add_argument(
    "--response-format",
    choices=get_args(ResponseFormat),
    default="auto",
    help="how the answer's JSON shape is asked for (llama.cpp: json_object_schema)",
)
parser.add_argument("--steps", type=int, default=3_000, help="environment steps in all")
parser.add_argument("--transcript-dir", type=Path, default=None, help="where it is written")
args = parser.parse_args()

family = get_family("mountain-car")
options = {
    "model": args.model,
    "api_base": args.api_base,
    "answer": "moves",
    "response_format": args.response_format,
    "timeout": 120,
}
teacher = build_teacher(family, "llm", options, seed=0)
teacher.run_dir = args.transcript_dir or Path(tempfile.mkdtemp(prefix="llm-teacher-"))
env = CurriculumEnv(family, teacher=teacher, horizon=1_000, seed=0, total_steps=args.steps)
obs, info = env.reset(seed=0)
for _ in range(args.steps):
    obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
    if terminated or truncated:
        obs, info = env.reset()
for entry in env.curriculum:
    print(entry["params"], entry["steps"], "steps")
print("transcript:", teacher.run_dir / "transcript.jsonl")
env.close()
