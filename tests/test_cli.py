"""The `gpmpc` command line: usage, unknown choices, and errors turned into messages and exit codes."""

import subprocess
import sys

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
    assert main(["evaluate", "-m", "controller=linear_mpc,nmpcc"]) == 2
    assert "unknown controller 'nmpcc'" in capsys.readouterr().err
    assert main(["bench", "gpu"]) == 2


def test_stage_error_exits_non_zero_with_the_fix(tmp_path):
    proc = subprocess.run(
        [sys.executable, "-m", "gpmpc.cli", "train", "experiment=planar2_train",
         f"paths.data_dir={tmp_path / 'data'}", f"paths.results_dir={tmp_path / 'results'}"],
        capture_output=True, text=True, timeout=120, cwd=tmp_path,
    )
    assert proc.returncode == 2, proc.stderr
    assert "missing input file" in proc.stderr and "gpmpc collect experiment=planar2_train" in proc.stderr
    assert "Traceback" not in proc.stderr
    assert not (tmp_path / "outputs").exists() and not (tmp_path / "data").exists()
