"""Teachers: the `Teacher` contract, `Feedback`, the registry and every teacher.

Reads `acl_llm.envs` (parameter spaces); never imports learners or the runner.
"""

from .base import EnvRecord, Feedback, Teacher, TeacherConfig, TeacherError
from .registry import TEACHERS, get_teacher
from .schedule import Stage

__all__ = [
    "TEACHERS",
    "EnvRecord",
    "Feedback",
    "Stage",
    "Teacher",
    "TeacherConfig",
    "TeacherError",
    "get_teacher",
]
