"""Teachers: the `Teacher` contract, `Feedback`, the registry and every teacher.

Reads `acl_llm.envs` (parameter spaces); never imports learners or the runner.
`CurriculumEnv` is a teacher's curriculum as a gymnasium env for any training loop;
`SharedCurriculum` one teacher's curriculum for the envs of many worker processes.
"""

from .base import EnvRecord, Feedback, Teacher, TeacherConfig, TeacherError
from .curriculum import CurriculumCore, CurriculumEntry, Decision
from .curriculum_env import CurriculumEnv
from .registry import TEACHERS, build_teacher, get_teacher
from .schedule import Stage
from .shared_curriculum import SharedCurriculum
from .shared_hub import SharedTeacherError

__all__ = [
    "TEACHERS",
    "CurriculumCore",
    "CurriculumEntry",
    "CurriculumEnv",
    "Decision",
    "EnvRecord",
    "Feedback",
    "SharedCurriculum",
    "SharedTeacherError",
    "Stage",
    "Teacher",
    "TeacherConfig",
    "TeacherError",
    "build_teacher",
    "get_teacher",
]
