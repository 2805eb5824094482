"""The LLM teacher's flags of ``runner compare``, made from `LLMConfig`'s fields.

Each flag's help is its field's description with the field's default, so help and
config cannot disagree. A flag left out sets nothing: the teacher's default applies and
config.json holds only the options given. A field that may be None (``temperature``,
``max_tokens``) takes ``null`` on the command line, as in ``--teacher-option``.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from types import NoneType
from typing import Any, get_args

from acl_llm.runner.cli.flags import field_help
from acl_llm.teachers.llm import LLMConfig
from acl_llm.teachers.llm.config import SHIPPED_DEFAULTS
from acl_llm.teachers.replay import ReplayConfig

#: LLMConfig fields with a flag of their own (``--api-base`` for ``api_base``), and type.
LLM_FLAGS: dict[str, type] = {
    "model": str,
    "api_base": str,
    "temperature": float,
    "max_tokens": int,
    "timeout": float,
    "response_format": str,
    "prompts": Path,
    "answer": str,
    "gguf": Path,
    "ctx": int,
    "gpu_layers": int,
    "chat_format": str,
    "server_threads": int,
}
#: ReplayConfig fields with a flag of their own.
REPLAY_FLAGS = ("transcript", "strict")
_METAVARS = {
    "prompts": "DIR",
    "gguf": "FILE",
    "ctx": "N",
    "gpu_layers": "N",
    "chat_format": "NAME",
    "server_threads": "N",
    "transcript": "FILE",
}
_EXAMPLES = {
    "model": "; e.g. gpt-4o-mini, ollama_chat/NAME, mock/rules or openai/NAME with --api-base"
}
#: What a command line gives for a field left to the model (None in the config).
NULL = "null"


class _Null:
    """``null`` given for a field that may be None (kept apart from a flag left out)."""

    def __repr__(self) -> str:
        return NULL


_NULL = _Null()


def _or_null(kind: type) -> Any:
    """An argparse type: ``kind``, or `_NULL` for ``null``."""

    def convert(text: str) -> Any:
        return _NULL if text.strip().lower() == NULL else kind(text)

    convert.__name__ = kind.__name__  # argparse names the type in its error
    return convert


def _nullable(config: type[Any], name: str) -> bool:
    return NoneType in get_args(config.model_fields[name].annotation)


class DefaultsFormatter(argparse.HelpFormatter):
    """Help that names each flag's default (when it has one and does not name it itself)."""

    def _get_help_string(self, action: argparse.Action) -> str | None:
        text = action.help
        if (
            text
            and "default" not in text
            and action.default not in (None, False, [])
            and action.default is not argparse.SUPPRESS
            and action.nargs != 0  # an on/off flag: its name says what it does
        ):
            text += " (default: %(default)s)"
        return text


def _help(config: type[Any], name: str) -> str:
    """`flags.field_help`, naming the default of the shipped model local where it has one."""
    local = SHIPPED_DEFAULTS.get(name) if config is LLMConfig else None
    shown = f"{local:g}" if isinstance(local, float) else local
    field_default = config.model_fields[name].default
    default = (
        f"{shown} for the shipped model local, else {field_default}" if local is not None else None
    )
    return field_help(config, name, default, _EXAMPLES.get(name, ""))


def add_llm_flags(parser: argparse.ArgumentParser, *, replay: bool = True) -> None:
    """The group of LLM teacher flags, and of transcript replay ones unless not ``replay``."""
    group = parser.add_argument_group(
        "LLM teacher (--teacher llm; every --teacher-option of it too)"
        + (" and transcript replay" if replay else "")
    )
    for name, kind in LLM_FLAGS.items():
        flag = "--" + name.replace("_", "-")
        choices = get_args(LLMConfig.model_fields[name].annotation)
        nullable = _nullable(LLMConfig, name) and LLMConfig.model_fields[name].default is not None
        group.add_argument(
            flag,
            type=_or_null(kind) if nullable else kind,
            help=_help(LLMConfig, name),
            metavar=_METAVARS.get(name),
            choices=choices if name in ("response_format", "answer") else None,
        )
    if not replay:
        return
    group.add_argument(
        "--transcript",
        type=Path,
        metavar="FILE",
        help=_help(ReplayConfig, "transcript") + " (--teacher replay)",
    )
    group.add_argument("--strict", action="store_true", help=_help(ReplayConfig, "strict"))


def llm_options(args: argparse.Namespace) -> dict[str, Any]:
    """The teacher options the LLM and replay flags given on the command line set."""
    options: dict[str, Any] = {}
    for key in (*LLM_FLAGS, *REPLAY_FLAGS):
        value = getattr(args, key, None)  # no replay flags: a parser without them
        if value is _NULL:
            options[key] = None
        elif value is not None and value is not False:
            options[key] = str(value) if isinstance(value, Path) else value
    return options
