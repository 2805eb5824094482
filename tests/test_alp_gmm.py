"""ALP-GMM and its EM, tested directly with a fake feedback loop (no RL)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from pydantic import Field, ValidationError

from acl_llm.envs import EnvFamily, EnvParams
from acl_llm.teachers import TEACHERS, Feedback, TeacherError, gmm
from acl_llm.teachers.alp_gmm import AlpGmmConfig, AlpGmmTeacher


class SquareParams(EnvParams):
    x: float = Field(ge=0.0, le=1.0, json_schema_extra={"harder": "up"})
    y: float = Field(ge=-1.0, le=1.0, json_schema_extra={"harder": "up"})


SQUARE = EnvFamily("square", SquareParams, build=lambda p: None, description="", solved_return=1.0)


def in_progress_region(p: SquareParams) -> bool:
    return p.x < 0.25  # a quarter of the space


class FakeLearner:
    """Returns rise with practice inside the region only; elsewhere a flat noisy return."""

    def __init__(self, seed: int) -> None:
        self.noise = np.random.default_rng(seed)
        self.practice = 0

    def play(self, p: SquareParams) -> float:
        skill = 0.0
        if in_progress_region(p):
            self.practice += 1
            skill = 250.0 * min(1.0, self.practice / 1000)
        return -50.0 + skill + float(self.noise.normal(0.0, 0.5))


def feedback(i: int, params: EnvParams, ret: float) -> Feedback:
    return Feedback(step=i, env_index=i, params=params, steps_in_env=1, episode_return=ret)


def drive(teacher: AlpGmmTeacher, learner: FakeLearner, episodes: int) -> list[EnvParams]:
    params = teacher.initial()
    played = []
    for i in range(episodes):
        played.append(params)
        params = teacher.next(feedback(i, params, learner.play(params)))
    return played


def test_registered_as_episode_teacher() -> None:
    assert TEACHERS.get("alp-gmm") is AlpGmmTeacher
    assert AlpGmmTeacher.decides == "episode"


def test_comes_to_favour_the_region_with_learning_progress() -> None:
    cfg = AlpGmmConfig(bootstrap=100, fit_every=50, window=200)
    teacher = AlpGmmTeacher(SQUARE, cfg, np.random.default_rng(3))
    played = drive(teacher, FakeLearner(4), 600)
    share = np.array([in_progress_region(p) for p in played])
    assert 0.1 < share[:100].mean() < 0.4  # bootstrap: uniform, about the region's area
    assert share[300:].mean() > 0.6  # later: most draws where the returns move
    assert teacher.summary()["gmm_fits"] == 11
    low, high = SQUARE.space.bounds()
    values = np.array([SQUARE.space.to_array(p) for p in played])
    assert (values >= low).all() and (values <= high).all()


def test_state_round_trip_continues_identically() -> None:
    cfg = AlpGmmConfig(bootstrap=30, fit_every=20, window=60, k_max=4)
    a = AlpGmmTeacher(SQUARE, cfg, np.random.default_rng(0))
    drive(a, FakeLearner(1), 80)
    state = json.loads(json.dumps(a.state_dict()))  # as saved in teacher_state.json
    b = AlpGmmTeacher(SQUARE, cfg, np.random.default_rng(99))
    b.load_state_dict(state)
    p = SquareParams(x=0.5, y=0.0)
    for i in range(40):
        ret = float(np.sin(i))
        pa, pb = a.next(feedback(i, p, ret)), b.next(feedback(i, p, ret))
        assert pa == pb
        p = pa
    assert a.summary() == b.summary()


def test_needs_the_episode_return() -> None:
    teacher = AlpGmmTeacher(SQUARE, AlpGmmConfig(), np.random.default_rng(0))
    p = teacher.initial()
    with pytest.raises(TeacherError, match="episode_return"):
        teacher.next(Feedback(step=0, env_index=0, params=p, steps_in_env=10))


def test_config_refuses_an_empty_component_range() -> None:
    with pytest.raises(ValidationError, match="k_min"):
        AlpGmmConfig(k_min=5, k_max=3)


def test_em_finds_two_separated_clusters_and_bic_picks_two() -> None:
    rng = np.random.default_rng(0)
    x = np.vstack([rng.normal([0.0, 0.0], 0.1, (150, 2)), rng.normal([3.0, 1.0], 0.2, (150, 2))])
    best = gmm.select(x, range(1, 5), np.random.default_rng(1), criterion="bic")
    assert best.k == 2
    means = best.means[np.argsort(best.means[:, 0])]
    np.testing.assert_allclose(means, [[0.0, 0.0], [3.0, 1.0]], atol=0.1)
    np.testing.assert_allclose(sorted(best.weights), [0.5, 0.5], atol=0.05)
    restored = gmm.GaussianMixture.from_dict(json.loads(json.dumps(best.to_dict())))
    assert restored.log_likelihood(x) == pytest.approx(best.log_likelihood(x))


def test_em_diagonal_keeps_covariances_diagonal() -> None:
    rng = np.random.default_rng(2)
    x = rng.multivariate_normal([0, 0], [[1.0, 0.8], [0.8, 1.0]], size=200)
    fitted = gmm.fit(x, 2, np.random.default_rng(0), diagonal=True)
    off = fitted.covs[:, 0, 1]
    np.testing.assert_array_equal(off, 0.0)
    full = gmm.fit(x, 1, np.random.default_rng(0))
    assert full.covs[0, 0, 1] == pytest.approx(np.cov(x, rowvar=False)[0, 1], rel=0.05)


def test_select_skips_counts_without_enough_points() -> None:
    x = np.random.default_rng(0).normal(size=(9, 2))  # 3 points per full 2-d component
    assert gmm.select(x, range(1, 8), np.random.default_rng(0)).k <= 3
    with pytest.raises(ValueError, match="too few points"):
        gmm.select(x[:2], [2], np.random.default_rng(0))


def test_em_starts_from_kmeans_clusters_unless_told_random() -> None:
    rng = np.random.default_rng(4)
    x = np.vstack([rng.normal([0.0, 0.0], 0.05, (200, 2)), rng.normal([1.0, 1.0], 0.05, (20, 2))])
    start = gmm.fit(x, 2, np.random.default_rng(0), max_iter=1)  # the k-means start, one EM step
    order = np.argsort(start.means[:, 0])
    np.testing.assert_allclose(start.means[order], [[0.0, 0.0], [1.0, 1.0]], atol=0.05)
    np.testing.assert_allclose(start.weights[order], [200 / 220, 20 / 220], atol=0.01)
    assert AlpGmmConfig().init == "kmeans"
    random = gmm.fit(x, 2, np.random.default_rng(0), max_iter=1, init="random")
    assert np.abs(random.means - start.means[order]).max() > 0.05  # random points, one step
