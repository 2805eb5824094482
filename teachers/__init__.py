"""Teachers: the `Teacher` contract, `Feedback`, the registry and every teacher.

Reads `acl_llm.envs` (parameter spaces); never imports learners or the runner.
`CurriculumEnv` is a teacher's curriculum as a gymnasium env for any training loop.
"""

from .base import EnvRecord, Feedback, Teacher, TeacherConfig, TeacherError
from .curriculum import CurriculumCore, CurriculumEntry, Decision
from .curriculum_env import CurriculumEnv
from .registry import TEACHERS, build_teacher, get_teacher
from .schedule import Stage

__all__ = [
    "TEACHERS",
    "CurriculumCore",
    "CurriculumEntry",
    "CurriculumEnv",
    "Decision",
    "EnvRecord",
    "Feedback",
    "Stage",
    "Teacher",
    "TeacherConfig",
    "TeacherError",
    "build_teacher",
    "get_teacher",
]
