import itertools
import json
from collections import Counter

import numpy as np
import pytest

from acl_llm.envs import UnknownNameError
from acl_llm.teachers import TEACHERS, Feedback, TeacherError, get_teacher
from acl_llm.teachers.random_order import RandomOrderTeacher
from acl_llm.teachers.replay import ReplayTeacher
from acl_llm.teachers.rules import RuleConfig, RuleTeacher


def make_feedback(params, returns, env_index=0):
    rows = tuple(
        {"step": 1000.0 * (i + 1), "env_index": env_index, "eval_return_mean": r}
        for i, r in enumerate(returns)
    )
    return Feedback(
        step=len(returns) * 1000,
        env_index=env_index,
        params=params,
        steps_in_env=len(returns) * 1000,
        rows=rows,
    )


@pytest.fixture
def rules(family):
    return RuleTeacher(family=family, config=RuleConfig(), rng=np.random.default_rng(0))


def test_registry_holds_the_builtin_teachers():
    assert {"rules", "random", "replay"} <= set(TEACHERS.names())
    with pytest.raises(UnknownNameError, match="unknown teacher 'no-such-teacher'"):
        get_teacher("no-such-teacher")


def test_each_teacher_takes_the_settings_of_its_generic_parameter(family):
    """``class T(Teacher[C])`` names C once: the registry validates options with it, and
    a teacher given other settings refuses them at once."""
    expected = {
        "rules": "RuleConfig",
        "random": "RandomOrderConfig",
        "replay": "ReplayConfig",
        "alp-gmm": "AlpGmmConfig",
        "dr": "DomainRandomizationConfig",
        "easy-to-hard": "EasyToHardConfig",
        "llm": "LLMConfig",
    }
    assert {name: get_teacher(name).Config.__name__ for name in expected} == expected
    assert RuleTeacher(family=family, config=RuleConfig()).config == RuleConfig()
    with pytest.raises(TypeError, match="RuleTeacher takes a RuleConfig, not a TeacherConfig"):
        RuleTeacher(family=family)
    with pytest.raises(TypeError, match="RandomOrderTeacher takes a RandomOrderConfig"):
        RandomOrderTeacher(family=family, config=RuleConfig())


def test_rules_start_easy_and_valid(rules, family):
    p = rules.initial()
    assert np.allclose(family.space.difficulty(p), 0.2)


@pytest.mark.parametrize(
    ("returns", "verdict"),
    [
        ([-150, -80, -20, 40, 90], "keep"),  # still rising: keep
        ([150, 205, 210, 220], "harder"),  # high return
        ([60, 62, 61, 63, 62, 61], "harder"),  # converged at a decent level
        ([-120, -110, -130, -125, -140, -135], "easier"),  # flat and poor: not learning
        ([-50, -60], "keep"),  # too few evaluations to judge
    ],
)
def test_rule_decisions_on_made_up_logs(rules, family, returns, verdict):
    start = rules.initial()
    proposal = rules.next(make_feedback(start, returns))
    change = family.space.difficulty(proposal) - family.space.difficulty(start)
    assert rules.judge(returns) == verdict
    if verdict == "keep":
        assert proposal == start
    elif verdict == "harder":
        assert np.allclose(change, RuleConfig().harder_step)
    else:
        assert np.allclose(change, -RuleConfig().easier_step)


def test_rules_stay_within_bounds_at_the_extremes(family):
    t = RuleTeacher(family=family, config=RuleConfig(start_level=1.0), rng=np.random.default_rng(0))
    hardest = t.initial()
    assert t.next(make_feedback(hardest, [250, 250, 250])) == hardest  # cannot go harder
    t = RuleTeacher(family=family, config=RuleConfig(start_level=0.0), rng=np.random.default_rng(0))
    easiest = t.initial()
    assert t.next(make_feedback(easiest, [-300] * 6)) == easiest
    assert -12 < easiest.gravity < 0


def test_rules_reject_bad_settings():
    with pytest.raises(ValueError, match="harder_step"):
        RuleConfig(harder_step=0)


STAGES = [
    {
        "params": {"gravity": -2.0 - i, "wind_power": float(i), "turbulence_power": 0.1 * i},
        "steps": 1000 * (i + 1),
    }
    for i in range(6)
]


def play(teacher):
    """What the runner does with a schedule teacher: (params, horizon) until done."""
    out = [(teacher.initial(), teacher.horizon(50))]
    while not teacher.done():
        p = teacher.next(make_feedback(out[-1][0], []))
        out.append((p, teacher.horizon(50)))
    return out


def test_random_order_uses_exactly_model1_environments(family):
    teacher = RandomOrderTeacher(
        family=family, config=RandomOrderTeacher.Config(stages=STAGES), rng=np.random.default_rng(5)
    )
    played = play(teacher)
    as_key = [(tuple(p.as_dict().items()), n) for p, n in played]
    want = [(tuple(family.params(s["params"]).as_dict().items()), s["steps"]) for s in STAGES]
    assert Counter(as_key) == Counter(want)
    assert as_key != want  # shuffled (this seed moves several)
    again = play(
        RandomOrderTeacher(
            family=family,
            config=RandomOrderTeacher.Config(stages=STAGES),
            rng=np.random.default_rng(5),
        )
    )
    assert again == played


def test_random_order_fixed_budget(family):
    cfg = RandomOrderTeacher.Config(stages=STAGES, steps_per_env=777)
    played = play(RandomOrderTeacher(family=family, config=cfg, rng=np.random.default_rng(0)))
    assert [n for _, n in played] == [777] * len(STAGES)


def test_replay_reproduces_a_recorded_curriculum_and_refuses_more(family, tmp_path):
    path = tmp_path / "curriculum.json"
    path.write_text(json.dumps(STAGES))
    teacher = ReplayTeacher(
        family=family, config=ReplayTeacher.Config(curriculum=path), rng=np.random.default_rng(0)
    )
    played = play(teacher)
    assert [(p.as_dict(), n) for p, n in played] == [(s["params"], s["steps"]) for s in STAGES]
    with pytest.raises(TeacherError, match="asked for environment 7 but holds only 6"):
        teacher.next(make_feedback(played[-1][0], []))


def test_replay_of_unreadable_or_invalid_curriculum(family, tmp_path):
    with pytest.raises(TeacherError, match="cannot read curriculum"):
        ReplayTeacher(
            family=family,
            config=ReplayTeacher.Config(curriculum=tmp_path / "no"),
            rng=np.random.default_rng(0),
        )
    bad = tmp_path / "bad.json"
    bad.write_text(
        json.dumps(
            [{"params": {"gravity": 3.0, "wind_power": 0.0, "turbulence_power": 0.0}, "steps": 10}]
        )
    )
    with pytest.raises(ValueError, match="gravity"):
        ReplayTeacher(
            family=family, config=ReplayTeacher.Config(curriculum=bad), rng=np.random.default_rng(0)
        )


@pytest.mark.parametrize("name", ["lunar-lander", "mountain-car"])
def test_easy_to_hard_rises_along_the_difficulty_axis_and_stops(name):
    from acl_llm.envs import get_family
    from acl_llm.teachers import build_teacher

    fam = get_family(name)
    teacher = build_teacher(fam, "easy-to-hard", {"levels": 4}, seed=0)
    plan = [teacher.initial()]
    while not teacher.done():
        plan.append(teacher.next(make_feedback(plan[-1], [0.0])))
    levels = [fam.space.difficulty(p) for p in plan]
    assert len(plan) == 4 and teacher.horizon(1234) == 1234
    np.testing.assert_allclose(levels[0], 0.0, atol=1e-9)
    np.testing.assert_allclose(levels[-1], 1.0, atol=1e-9)
    assert all((b > a).all() for a, b in itertools.pairwise(levels))
    with pytest.raises(TeacherError, match="holds 4 environments"):
        teacher.next(make_feedback(plan[-1], [0.0]))
    with pytest.raises(ValueError, match="must not be below start"):
        build_teacher(fam, "easy-to-hard", {"start": 0.8, "end": 0.2}, seed=0)
