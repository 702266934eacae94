"""The package as a user installs it: a wheel built from the repository, installed in a fresh virtual environment
(the test environment's dependencies reused through a path file), runs a stage from outside the checkout."""

from __future__ import annotations

import subprocess
import sys
import sysconfig
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def test_every_source_package_is_listed_in_pyproject():
    listed = set(tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"])
    found = {
        ".".join(p.parent.relative_to(ROOT).parts)
        for top in ("gpmpc", "pipeline")
        for p in (ROOT / top).rglob("__init__.py")
    }
    assert found <= listed, f"add to [tool.setuptools] packages: {sorted(found - listed)}"


@pytest.fixture(scope="module")
def installed(tmp_path_factory) -> Path:
    """bin/ folder of a fresh venv holding the wheel built from this checkout."""
    tmp = tmp_path_factory.mktemp("wheel")
    subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "wheel",
            "-q",
            "--no-deps",
            "--no-build-isolation",
            "-w",
            str(tmp / "dist"),
            str(ROOT),
        ],
        check=True,
        capture_output=True,
        timeout=300,
    )
    wheels = list((tmp / "dist").glob("gpmpc-*.whl"))
    assert len(wheels) == 1
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(tmp / "venv")], check=True, timeout=120)
    venv_python = tmp / "venv" / "bin" / "python"
    site = subprocess.run(
        [str(venv_python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
        check=True,
        capture_output=True,
        text=True,
    ).stdout.strip()
    deps = sysconfig.get_paths()["purelib"]  # the test env's dependencies (their own .pth files processed too)
    (Path(site) / "deps.pth").write_text(f"import site; site.addsitedir({deps!r})\n")
    subprocess.run(
        [sys.executable, "-m", "pip", "--python", str(venv_python), "install", "-q", "--no-deps", str(wheels[0])],
        check=True,
        capture_output=True,
        timeout=300,
    )
    return tmp / "venv" / "bin"


def _gpmpc(bin_dir: Path, cwd: Path, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([str(bin_dir / "gpmpc"), *args], capture_output=True, text=True, cwd=cwd, timeout=600)


def test_installed_wheel_has_its_config_version_and_runs_a_stage(installed, tmp_path):
    version = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["version"]
    out = _gpmpc(installed, tmp_path, "--version")
    assert out.returncode == 0 and out.stdout.strip() == f"gpmpc {version}", out.stderr
    where = subprocess.run(
        [str(installed / "python"), "-c", "import gpmpc.resources as r; print(r.conf_dir())"],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        check=True,
    ).stdout.strip()
    assert where.startswith(str(installed.parent)) and Path(where, "config.yaml").is_file()
    job = _gpmpc(installed, tmp_path, "collect", "experiment=ur10e_joint", "--cfg", "job")
    assert job.returncode == 0, job.stderr
    assert "name: ur10e_joint" in job.stdout and "urdf_true: data/robots/ur10e.urdf" in job.stdout
    run = _gpmpc(
        installed,
        tmp_path,
        "collect",
        "experiment=planar2_train",
        "experiment.duration=0.05",
        "progress_every=0",
        "paths.variant=_wheel",
    )
    assert run.returncode == 0, run.stderr
    assert (tmp_path / "data" / "planar2_train" / "collect_wheel.mcap").is_file()
    assert not (tmp_path / "outputs").exists()


def test_installed_wheel_finds_the_shipped_robot_descriptions(installed, tmp_path):
    code = (
        "from omegaconf import OmegaConf; from gpmpc.robots.config_fields import resolve_urdf; "
        "p = resolve_urdf(OmegaConf.create({'urdf_true': 'data/robots/ur10e.urdf'}), 'urdf_true', 'x', 'y'); "
        "print(p)"
    )
    out = subprocess.run([str(installed / "python"), "-c", code], capture_output=True, text=True, cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    assert out.stdout.startswith(str(installed.parent)) and out.stdout.strip().endswith("_robots/ur10e.urdf")
