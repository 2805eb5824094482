"""The release: `python -m build` makes an sdist and a wheel that `twine check` passes, and
the wheel, installed into a fresh virtual environment, runs `runner list` and a smoke
compare from there (prompts and presets come along), away from the source tree."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import sysconfig
import tomllib
from pathlib import Path

import pytest
from cliargs import split_argv

ROOT = Path(__file__).resolve().parents[1]


def run(*cmd: str | Path, **kwargs: object) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [str(c) for c in cmd], check=True, capture_output=True, text=True, **kwargs
    )  # type: ignore[call-overload]


@pytest.fixture(scope="module")
def dist(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("dist")
    # --no-isolation: the build backend of this environment, so no download is needed
    run(sys.executable, "-m", "build", "--no-isolation", "--outdir", out, ROOT)
    return out


def test_sdist_and_wheel_pass_twine_check(dist: Path) -> None:
    version = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["version"]
    wheels, sdists = list(dist.glob("*.whl")), list(dist.glob("*.tar.gz"))
    assert [w.name for w in wheels] == [f"acl_llm-{version}-py3-none-any.whl"]
    assert [s.name for s in sdists] == [f"acl_llm-{version}.tar.gz"]
    out = run(sys.executable, "-m", "twine", "check", "--strict", *wheels, *sdists)
    assert out.stdout.count("PASSED") == 2


def test_wheel_runs_in_a_fresh_venv(dist: Path, tmp_path: Path) -> None:
    venv = tmp_path / "venv"
    run(sys.executable, "-m", "venv", "--without-pip", venv)
    python = venv / "bin" / "python"
    site = Path(
        run(
            python, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"
        ).stdout.strip()
    )
    # The dependencies (torch, gymnasium, ...) come from this environment's site-packages,
    # as a plain path: its .pth files (this checkout's editable install) are not processed.
    deps = [p for p in sys.path if p.endswith("site-packages")] or [
        sysconfig.get_paths()["purelib"]
    ]
    (site / "zz_dependencies.pth").write_text("\n".join(deps) + "\n")
    wheel = next(dist.glob("*.whl"))
    run(
        sys.executable,
        "-m",
        "pip",
        "--python",
        python,
        "install",
        "-q",
        "--no-deps",
        "--no-index",
        wheel,
    )
    env = {**os.environ, "PYTHONPATH": "", "LITELLM_LOCAL_MODEL_COST_MAP": "True"}
    where = run(
        python, "-c", "import acl_llm.runner as r; print(r.__file__)", env=env, cwd=tmp_path
    ).stdout.strip()
    assert where.startswith(str(site)), where  # the installed copy, not this checkout
    runner = venv / "bin" / "runner"
    version = run(runner, "--version", env=env, cwd=tmp_path).stdout
    assert "acl-llm" in version
    listing = run(runner, "list", env=env, cwd=tmp_path).stdout
    for name in ("rules", "llm", "fast-dqn", "lunar-lander", "mountain-car", "smoke"):
        assert name in listing, name
    out = tmp_path / "run"
    argv = split_argv(
        "compare --preset smoke --teacher llm --model mock/rules --baseline random "
        "--total-steps 1500 --steps-per-env 500 --test-episodes 1 --quiet"
    )
    run(runner, *argv, "--out", out, env=env, cwd=tmp_path)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["model1"]["teacher"] == "llm" and summary["model1"]["decisions"] >= 1
    # the prompts came from the installed package's templates
    transcript = (out / "model1" / "transcript.jsonl").read_text()
    header = json.loads(transcript.splitlines()[0])
    assert header["prompts"] == "package" and "initial_system" in header["templates"]
    assert "acl-llm:task" in transcript
