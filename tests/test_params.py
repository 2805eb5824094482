import math

import numpy as np
import pytest
from pydantic import ValidationError

from acl_llm.envs import FAMILIES, UnknownNameError, get_family
from acl_llm.envs.lunar_lander import LunarLanderParams

GOOD = {"gravity": -10.0, "wind_power": 5.0, "turbulence_power": 1.0}


def params(**change):
    return LunarLanderParams.model_validate({**GOOD, **change})


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("gravity", -11.999),
        ("gravity", -0.001),
        ("wind_power", 0.0),
        ("wind_power", 20.0),
        ("wind_power", 10),
        ("turbulence_power", 0.0),
        ("turbulence_power", 2.0),
    ],
)
def test_inside_and_on_closed_bounds_are_valid(field, value):
    assert getattr(params(**{field: value}), field) == value


@pytest.mark.parametrize(
    ("field", "value", "bound"),
    [
        ("gravity", -12.0, "greater than -12"),
        ("gravity", 0.0, "less than 0"),
        ("gravity", -12.5, "greater than -12"),
        ("gravity", 1.0, "less than 0"),
        ("wind_power", -0.01, "greater than or equal to 0"),
        ("wind_power", 20.01, "less than or equal to 20"),
        ("turbulence_power", -0.5, "greater than or equal to 0"),
        ("turbulence_power", 2.0001, "less than or equal to 2"),
    ],
)
def test_on_open_and_past_bounds_name_field_and_bound(field, value, bound):
    with pytest.raises(ValidationError) as info:
        params(**{field: value})
    (err,) = info.value.errors()
    assert err["loc"] == (field,)
    assert bound in err["msg"]


@pytest.mark.parametrize(
    "change",
    [
        {"gravity": math.nan},
        {"wind_power": math.inf},
        {"gravity": "-10"},
        {"wind_power": None},
        {"turbulence_power": True},
        {"extra": 1.0},
    ],
)
def test_non_numbers_and_extra_keys_are_rejected(change):
    with pytest.raises(ValidationError):
        params(**change)


def test_missing_key_is_rejected():
    with pytest.raises(ValidationError, match="turbulence_power"):
        LunarLanderParams.model_validate({"gravity": -5.0, "wind_power": 1.0})


def test_space_reads_bounds_from_the_model(family):
    space = family.space
    assert space.names == ["gravity", "wind_power", "turbulence_power"]
    g = space["gravity"]
    assert (g.low, g.high, g.low_open, g.high_open, g.harder) == (-12.0, 0.0, True, True, "down")
    assert g.interval() == "(-12, 0)"
    assert space["wind_power"].interval() == "[0, 20]"
    schema = space.json_schema()
    assert schema["properties"]["gravity"]["exclusiveMinimum"] == -12.0
    assert schema["properties"]["turbulence_power"]["maximum"] == 2.0
    assert schema["additionalProperties"] is False


def test_clipping_and_difficulty_stay_inside(family):
    space = family.space
    easiest = space.from_difficulty(np.zeros(3))
    hardest = space.from_difficulty(np.ones(3))
    assert -12 < hardest.gravity < easiest.gravity < 0
    assert easiest.wind_power == 0 and hardest.wind_power == 20
    assert np.allclose(space.difficulty(hardest), 1.0)
    assert space.from_array(np.array([-50.0, 99.0, -1.0])).wind_power == 20.0


def test_test_set_is_uniform_seeded_and_valid(family):
    a = family.test_set(10, seed=7)
    assert a == family.test_set(10, seed=7)
    assert a != family.test_set(10, seed=8)
    many = np.array([family.space.to_array(p) for p in family.test_set(2000, seed=1)])
    low, high = family.space.bounds()
    assert (many >= low).all() and (many <= high).all()
    # uniform: each parameter's mean near the middle of its range, quartiles near 1/4, 3/4
    pos = (many - low) / (high - low)
    assert np.allclose(pos.mean(axis=0), 0.5, atol=0.03)
    assert np.allclose(np.quantile(pos, 0.25, axis=0), 0.25, atol=0.04)


def test_unit_cube_maps_onto_the_bounds_or_a_box_and_back(family):
    space = family.space
    low, high = space.bounds()
    assert np.array_equal(space.to_unit(space.from_array(low)), np.zeros(3))
    assert np.array_equal(space.to_unit(space.from_array(high)), np.ones(3))
    for p in family.test_set(20, seed=2):
        assert np.allclose(space.to_array(space.from_unit(space.to_unit(p))), space.to_array(p))
    box = (np.array([-8.0, 0.0, 0.5]), np.array([-4.0, 10.0, 1.5]))
    middle = space.from_unit(np.full(3, 0.5), box)
    assert space.to_array(middle).tolist() == [-6.0, 5.0, 1.0]
    assert np.allclose(space.to_unit(middle, box), 0.5)
    # outside the bounds, the point is clipped inside them like from_array
    assert space.to_array(space.from_unit(np.array([2.0, -1.0, 0.5]))).tolist() == [
        high[0],
        0.0,
        1.0,
    ]


def test_factory_builds_a_seeded_windy_lander(family):
    p = params()
    env1, env2 = family.make(p, seed=3), family.make(p, seed=3)
    u = env1.unwrapped
    assert (u.gravity, u.wind_power, u.turbulence_power, u.enable_wind) == (-10.0, 5.0, 1.0, True)
    o1 = [env1.step(0)[0] for _ in range(20)]
    o2 = [env2.step(0)[0] for _ in range(20)]
    assert np.array_equal(np.array(o1), np.array(o2))


def test_family_registry():
    assert "lunar-lander" in FAMILIES.names()
    with pytest.raises(UnknownNameError, match="unknown env family 'moon'"):
        get_family("moon")
