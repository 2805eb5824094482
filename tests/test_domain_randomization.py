"""Domain randomization: uniform draws within the space, or within a configured sub-box."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from acl_llm.envs import get_family
from acl_llm.teachers import TEACHERS, Feedback, TeacherError
from acl_llm.teachers.domain_randomization import (
    DomainRandomizationConfig,
    DomainRandomizationTeacher,
)

FAMILY = get_family("lunar-lander")


def draws(box: dict[str, tuple[float, float]] | None = None, n: int = 3000) -> np.ndarray:
    teacher = DomainRandomizationTeacher(
        FAMILY, DomainRandomizationConfig(box=box or {}), np.random.default_rng(7)
    )
    p = teacher.initial()
    out = [FAMILY.space.to_array(p)]
    for i in range(n - 1):
        p = teacher.next(
            Feedback(step=i, env_index=i, params=p, steps_in_env=1, episode_return=0.0)
        )
        out.append(FAMILY.space.to_array(p))
    return np.array(out)


def assert_uniform(values: np.ndarray, low: float, high: float) -> None:
    assert values.min() >= low and values.max() <= high
    assert values.max() - values.min() > 0.98 * (high - low)  # reaches both ends
    p = stats.kstest(values, stats.uniform(loc=low, scale=high - low).cdf).pvalue
    assert p > 1e-3, f"not uniform on [{low}, {high}] (KS p={p:.2g})"


def test_registered_as_episode_teacher() -> None:
    assert TEACHERS.get("dr") is DomainRandomizationTeacher
    assert DomainRandomizationTeacher.decides == "episode"


def test_draws_are_uniform_within_the_bounds() -> None:
    values = draws()
    for i, spec in enumerate(FAMILY.space.specs):
        assert_uniform(values[:, i], spec.inner_low, spec.inner_high)
    assert (values[:, 0] > -12.0).all() and (values[:, 0] < 0.0).all()  # open gravity bounds


def test_draws_stay_in_the_sub_box_and_the_rest_uses_the_whole_range() -> None:
    values = draws({"wind_power": (0.0, 5.0), "gravity": (-12.0, -9.0)})
    names = FAMILY.space.names
    assert_uniform(values[:, names.index("wind_power")], 0.0, 5.0)
    gravity = values[:, names.index("gravity")]
    assert_uniform(gravity, FAMILY.space["gravity"].inner_low, -9.0)
    assert (gravity > -12.0).all()  # an open bound in the box is still kept open
    turbulence = FAMILY.space["turbulence_power"]
    assert_uniform(values[:, names.index("turbulence_power")], turbulence.low, turbulence.high)


@pytest.mark.parametrize(
    ("box", "message"),
    [
        ({"wind_power": (0.0, 25.0)}, r"wind_power \[0, 25\] must be an ordered range within"),
        ({"wind_power": (5.0, 1.0)}, "wind_power"),
        ({"gravity": (-13.0, -1.0)}, r"gravity .* within \(-12, 0\)"),
        ({"wind": (0.0, 1.0)}, "unknown parameter"),
    ],
)
def test_a_box_outside_the_space_is_refused(box: dict, message: str) -> None:
    with pytest.raises(TeacherError, match=message):
        DomainRandomizationTeacher(FAMILY, DomainRandomizationConfig(box=box))
