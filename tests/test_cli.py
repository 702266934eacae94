"""The `gpmpc` command line: usage, unknown choices, and errors turned into messages and exit codes."""

import subprocess
import sys

import pytest

from gpmpc.cli import main


def test_help_lists_every_stage(capsys):
    assert main(["--help"]) == 0
    out = capsys.readouterr().out
    for stage in ("collect", "train", "evaluate", "tabulate", "bench"):
        assert stage in out


def test_unknown_stage_and_experiment_are_refused(capsys):
    assert main(["fly"]) == 2
    assert "unknown stage 'fly'" in capsys.readouterr().err
    assert main(["collect", "experiment=planar2_tarin"]) == 2
    err = capsys.readouterr().err
    assert "unknown experiment 'planar2_tarin'" in err and "planar2_train" in err
    assert main(["bench", "gpu"]) == 2


def test_version_is_the_installed_distributions(capsys):
    from importlib.metadata import version

    assert main(["--version"]) == 0
    assert capsys.readouterr().out.strip() == f"gpmpc {version('gpmpc')}"


def _fresh_cli(*args: str) -> subprocess.CompletedProcess:
    """``gpmpc <args>`` in a fresh interpreter, printing afterwards which heavy modules had been imported."""
    code = (
        "import sys; from gpmpc.cli import main; rc = main(sys.argv[1:]); "
        "print('imported:', sorted(m for m in ('torch', 'casadi', 'pybullet') if m in sys.modules)); "
        "sys.exit(rc)"
    )
    return subprocess.run([sys.executable, "-c", code, *args], capture_output=True, text=True, timeout=120)


@pytest.mark.parametrize(
    "args, field",
    [
        (("train", "seed=abc"), "'seed'"),  # schema type (gpmpc/config_schema.py)
        (("collect", "+sed=1"), "'sed'"),  # unknown key, with the near name
        (("evaluate", "controller.mpc.horizon=abc"), "'controller.mpc.horizon'"),  # group value vs its file
        (("collect", "paths.data_dir=[1,2]"), "'paths.data_dir'"),
        (("collect", "experiment=planar2_tarin"), "'experiment'"),
    ],
)
def test_bad_values_fail_at_once_naming_the_field(args, field):
    out = _fresh_cli(*args)
    assert out.returncode == 2, out.stderr
    assert f"config field {field}" in out.stderr and "fix:" in out.stderr and "Traceback" not in out.stderr
    assert "imported: []" in out.stdout  # refused before any stage code (torch, casadi, pybullet) was loaded


def test_sweep_syntax_is_left_to_hydra():
    from gpmpc.stages.command_line import plain_overrides

    args = [
        "-m",
        "experiment=glob(planar2_*)",
        "seed=range(0,3)",
        "controller=choice(linear_mpc,nmpc)",
        "gp=svgp,vfe",
        "paths.variant=_x",
        "hydra.launcher.n_jobs=2",
    ]
    assert plain_overrides(args) == ["paths.variant=_x"]
    assert plain_overrides(["--help"]) is None and plain_overrides(["--config-dir", "/elsewhere"]) is None


def test_help_of_a_stage_says_what_it_does():
    out = subprocess.run(
        [sys.executable, "-m", "gpmpc.cli", "evaluate", "--help"], capture_output=True, text=True, timeout=120
    )
    assert out.returncode == 0, out.stderr
    first = out.stdout.splitlines()[0]
    assert first.startswith("gpmpc evaluate: Runs one controller")
    assert "controller: gp_mpc, linear_mpc, nmpc" in out.stdout
    assert len(out.stdout.splitlines()) < 40  # a paragraph and the groups, not the whole composed config


def test_stage_error_exits_non_zero_with_the_fix(tmp_path):
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "gpmpc.cli",
            "train",
            "experiment=planar2_train",
            f"paths.data_dir={tmp_path / 'data'}",
            f"paths.results_dir={tmp_path / 'results'}",
        ],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=tmp_path,
    )
    assert proc.returncode == 2, proc.stderr
    assert "missing input file" in proc.stderr and "gpmpc collect experiment=planar2_train" in proc.stderr
    assert "Traceback" not in proc.stderr
    assert not (tmp_path / "outputs").exists() and not (tmp_path / "data").exists()
