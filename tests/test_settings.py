"""Every number that enters a config is finite or refused, a bool is not a number, and
what is written reads back the same (envs/settings.py): for every teacher's and
learner's config and the run's, from Python and from the command line."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import pytest
from cliargs import split_argv
from pydantic import BaseModel, ValidationError

from acl_llm.envs.settings import Settings, takes_bool
from acl_llm.learners.dqn_config import DQNConfig
from acl_llm.learners.sb3_config import SB3DQNConfig, SB3PPOConfig
from acl_llm.runner.artifacts import rundir
from acl_llm.runner.cli import main
from acl_llm.runner.experiment.config import RunConfig
from acl_llm.teachers import TEACHERS, get_teacher

NON_FINITE = [math.inf, -math.inf, math.nan]
#: Every settings model a user's values reach: each teacher's, each learner's, the run's.
MODELS: list[type[BaseModel]] = [
    *(get_teacher(name).Config for name in TEACHERS.names()),
    DQNConfig,
    SB3DQNConfig,
    SB3PPOConfig,
    RunConfig,
]


def number_fields(model: type[BaseModel]) -> list[str]:
    """The fields of ``model`` that take a number and no bool (floats, ints, lists of them)."""
    return [name for name, field in model.model_fields.items() if not takes_bool(field.annotation)]


def read_back(config: BaseModel) -> BaseModel:
    """``config`` as `rundir.write_json` writes it, read and validated again."""
    text = rundir.json_text(config.model_dump(mode="json"))
    return type(config).model_validate(json.loads(text))


@pytest.mark.parametrize("model", MODELS, ids=lambda m: m.__name__)
def test_every_field_refuses_non_finite_numbers_and_bools_where_numbers_go(model):
    assert issubclass(model, Settings)
    for name in model.model_fields:
        for value in NON_FINITE:
            try:
                made = model.model_validate({name: value})
            except ValidationError as exc:
                assert exc.errors()[0]["loc"][0] == name
                continue
            # only a field that holds no numbers (text, a path) takes it, as text
            assert read_back(made) == made, (name, value)
    for name in number_fields(model):
        with pytest.raises(ValidationError, match="is a bool, where a number is expected"):
            model.model_validate({name: True})


@pytest.mark.parametrize("model", MODELS, ids=lambda m: m.__name__)
def test_a_config_written_and_read_back_is_the_same(model):
    """Each model's defaults, and each of its number fields at a few finite values it
    accepts (or inf, which it must refuse): written as JSON and read back, an equal
    object; no value turns into null on the way."""
    values: list[Any] = [0.1, 1e-300, 5e-324, 1.7976931348623157e308, -0.0, 10**30, *NON_FINITE]
    made = [model()] if all(not f.is_required() for f in model.model_fields.values()) else []
    for name in number_fields(model):
        for value in values:
            try:
                made.append(model.model_validate({name: value}))
            except ValidationError:
                continue  # out of the field's bounds, or not finite
    assert made
    for config in made:
        assert read_back(config) == config


@pytest.mark.parametrize(
    "table",
    ["teacher_options", "baseline_options", "learner_options"],
)
@pytest.mark.parametrize("value", [*NON_FINITE, [0.0, math.inf], {"a": {"b": math.nan}}])
def test_option_tables_refuse_non_finite_numbers_at_any_depth(table, value):
    with pytest.raises(ValidationError, match="is not a finite number") as info:
        RunConfig.model_validate({table: {"opt": value}})
    assert info.value.errors()[0]["loc"] == (table,)
    assert "opt" in info.value.errors()[0]["msg"]


#: The issue's fault reproductions: a command's teacher/learner options -> the message.
BAD_OPTIONS = [
    ("--teacher adr --teacher-option high_return=Infinity", "high_return: inf is not a finite"),
    ("--teacher adr --teacher-option high_return=NaN", "high_return: nan is not a finite"),
    ("--teacher goal-gan --teacher-option lr=Infinity", "lr: inf is not a finite"),
    ("--teacher rules --learner-option max_grad_norm=Infinity", "max_grad_norm: inf is not"),
    ("--teacher spdl --teacher-option initial_std=Infinity", "initial_std: inf is not"),
    ("--teacher spdl --teacher-option std_min=Infinity", "std_min: inf is not"),
    ("--teacher spdl --teacher-option std_min=1e999", "std_min: inf is not"),
    ("--teacher goal-gan --teacher-option noise_level=Infinity", "noise_level: inf is not"),
    (
        "--teacher goal-gan --teacher-option return_range=[-Infinity,0]",
        "return_range[0]: -inf is not a finite number",
    ),
    ("--teacher covar-gmm --teacher-option bootstrap=true", "bootstrap: true is a bool"),
    ("--teacher goal-gan --teacher-option pretrain=1", "pretrain: 1 is not a bool"),
    ("--teacher goal-gan --teacher-option hidden=1000000", "hidden: Input should be less than"),
    ("--teacher rules --learner-option hidden=[1000000]", "less than or equal to 4096"),
    ("--teacher rules --learner-option buffer_size=1000000000000", "less than or equal to"),
]


@pytest.mark.parametrize(("options", "message"), BAD_OPTIONS)
def test_bad_options_exit_2_naming_them_and_write_nothing(tmp_path, capsys, options, message):
    """Each was accepted (written as null, or failing mid-run with config.json and
    metrics.jsonl left behind, or running to exit 0 with a teacher that never moved)."""
    out = tmp_path / "run"
    code = main([*split_argv(f"compare --preset smoke {options} --quiet --out"), str(out)])
    err = capsys.readouterr().err
    assert code == 2, err
    assert message in err
    assert not out.exists()


def test_a_grid_refuses_non_finite_numbers_from_flags_and_from_toml(tmp_path: Path, capsys):
    spec = tmp_path / "spec.toml"
    spec.write_text('teachers = ["adr"]\npresets = ["smoke"]\n[teacher_options.adr]\nstep = inf\n')
    assert main(["sweep", "--spec", str(spec), "--out", str(tmp_path / "a")]) == 2
    assert "step: inf is not a finite number" in capsys.readouterr().err
    flags = "sweep --teachers adr --presets smoke --teacher-option adr.high_return=-Infinity"
    assert main([*split_argv(flags), "--out", str(tmp_path / "b")]) == 2
    assert "high_return: -inf is not a finite number" in capsys.readouterr().err
    assert (
        main(
            [
                *split_argv("sweep --teachers rules --presets smoke --set dqn.lr=NaN"),
                "--out",
                str(tmp_path / "c"),
            ]
        )
        == 2
    )
    assert "lr: nan is not a finite number" in capsys.readouterr().err
    assert not any((tmp_path / name).exists() for name in "abc")
