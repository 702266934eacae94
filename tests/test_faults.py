"""Faults at the command line: typed config errors, runs that would do nothing, file-system faults, SIGTERM and
kill -9 mid-stage (outputs intact, the next run cleans up)."""

from __future__ import annotations

import errno
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from gpmpc.atomic import atomic_write_text, remove_stale_temps, temp_path_for
from gpmpc.errors import ConfigError
from gpmpc.stages import common
from gpmpc.stages.config_check import check_against_defaults
from tests.conftest import compose_cfg

ROOT = Path(__file__).resolve().parents[1]


def _default_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def gpmpc(*args: str, tmp: Path, wait: bool = True, **kw):
    cmd = [
        sys.executable,
        "-m",
        "gpmpc.cli",
        *args,
        f"paths.data_dir={tmp / 'data'}",
        f"paths.results_dir={tmp / 'results'}",
        "progress_every=0",
    ]
    if not wait:  # Ctrl-C enabled in the child: a shell's background job (e.g. a CI runner's) inherits it ignored
        return subprocess.Popen(
            cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, preexec_fn=_default_sigint, **kw
        )
    return subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=300, **kw)


@pytest.mark.parametrize(
    "override, field",
    [
        ("experiment.duration=ten", "experiment.duration"),
        ("tuning.horizon=abc", "tuning.horizon"),
        ("+controller.mpc.horizn=5", "controller.mpc.horizn"),
        ("+gp.learning_rat=0.1", "gp.learning_rat"),
        ("robot.limits.qd_max=1.0", "robot.limits.qd_max"),
        ("sim.dt=nan", "sim.dt"),  # a NaN or inf anywhere: the run config is logged (it failed there, unnamed)
        ("gp.learning_rate=inf", "gp.learning_rate"),
        ("experiment.q0_deg=[nan,0]", "experiment.q0_deg"),
    ],
)
def test_badly_typed_or_unknown_values_are_config_errors(override, field):
    cfg = compose_cfg(["experiment=planar2_train", override])
    with pytest.raises(ConfigError) as err:
        check_against_defaults(cfg, compose_cfg(["experiment=planar2_train"]))
    assert err.value.field == field


@pytest.mark.parametrize("override, field", [("seed=abc", "seed"), ("paths.variant=[1]", "paths.variant")])
def test_stage_level_settings_are_typed_at_composition(override, field):
    from hydra.errors import ConfigCompositionException

    from gpmpc.stages.command_line import check_command_line

    with pytest.raises(ConfigCompositionException):  # the schema (gpmpc/config_schema.py)
        compose_cfg(["experiment=planar2_train", override])
    with pytest.raises(ConfigError) as err:
        check_command_line(["experiment=planar2_train", override])
    assert err.value.field == field


@pytest.mark.parametrize(
    "override, field",
    [
        ("seed=-1", "seed"),
        ("seed=4294967296", "seed"),  # torch.manual_seed overflowed (a traceback) on 1e23
        ("paths.data_dir=", "paths.data_dir"),  # wrote into the working directory
        ("max_qp_failure_share=1.5", "max_qp_failure_share"),
        ("max_qp_failure_share=-0.1", "max_qp_failure_share"),
        ("progress_every=-0.25", "progress_every"),
        ("progress_every=2", "progress_every"),
    ],
)
def test_stage_level_settings_out_of_range_are_config_errors(override, field):
    from gpmpc.stages.config_check import check_root_values

    check_root_values(compose_cfg(["experiment=planar2_train"]))  # the defaults pass
    with pytest.raises(ConfigError) as err:
        check_root_values(compose_cfg(["experiment=planar2_train", override]))
    assert err.value.field == field


def test_an_added_unknown_top_level_key_is_refused_by_the_command_line_check():
    from gpmpc.stages.command_line import check_command_line

    with pytest.raises(ConfigError) as err:
        check_command_line(["experiment=planar2_train", "+sed=1"])
    assert err.value.field == "sed" and "seed" in err.value.fix


def test_a_mapping_may_be_set_to_null_but_not_to_a_scalar():
    """bench.reference=null (documented: no reference fit) replaces a mapping; a scalar there is a type error naming
    the field (it was reported as an unknown key with itself as the nearest name)."""
    reference = compose_cfg(["experiment=planar2_train", "bench=gp"])
    check_against_defaults(compose_cfg(["experiment=planar2_train", "bench=gp", "bench.reference=null"]), reference)
    with pytest.raises(ConfigError) as err:
        check_against_defaults(compose_cfg(["experiment=planar2_train", "bench=gp", "bench.reference=3"]), reference)
    assert err.value.field == "bench.reference" and "mapping" in str(err.value)


def test_group_choices_are_part_of_the_reference():
    cfg = compose_cfg(["experiment=planar2_train", "gp=vfe", "gp.iterations=5", "+tabulate.experiments.x=[nmpc]"])
    check_against_defaults(cfg, compose_cfg(["experiment=planar2_train", "gp=vfe"]))


def test_cli_reports_a_typed_error_with_exit_code_2(tmp_path):
    out = gpmpc("collect", "experiment=planar2_train", "seed=abc", tmp=tmp_path)
    assert out.returncode == 2 and "config field 'seed'" in out.stderr and "Traceback" not in out.stderr
    out = gpmpc("train", "experiment=planar2_train", "+gp.learning_rat=0.1", tmp=tmp_path)
    assert out.returncode == 2 and "did you mean 'learning_rate'" in out.stderr


def test_a_run_shorter_than_one_control_period_is_refused(tmp_path):
    with pytest.raises(ConfigError, match="shorter than one control period"):
        common.n_steps(compose_cfg(["experiment=planar2_train", "experiment.duration=0.004"]))
    out = gpmpc("collect", "experiment=planar2_train", "experiment.duration=0.004", tmp=tmp_path)
    assert out.returncode == 2 and not (tmp_path / "data").exists()


@pytest.mark.parametrize(
    "make, fix",
    [
        (lambda tmp: (tmp / "data").write_text("a file"), "a file stands where a folder is expected"),
        (lambda tmp: None, "file name is too long"),
    ],
)
def test_file_system_faults_name_the_path_and_the_fix(tmp_path, make, fix):
    make(tmp_path)
    extra = ["paths.variant=_" + "x" * 300] if "long" in fix else []
    out = gpmpc("collect", "experiment=planar2_train", "experiment.duration=0.05", *extra, tmp=tmp_path)
    assert out.returncode == 2 and fix in out.stderr and "Traceback" not in out.stderr


@pytest.mark.parametrize(
    "code, fix", [(errno.ENOSPC, "disk is full"), (errno.EROFS, "read-only"), (errno.EACCES, "no permission")]
)
def test_os_errors_of_any_stage_become_clear_errors(code, fix, capsys):
    from pipeline._entry import run_stage

    def stage(_cfg):
        raise OSError(code, os.strerror(code), "/some/out.npz")

    with pytest.raises(SystemExit) as done:
        run_stage("train", stage, compose_cfg(["experiment=planar2_train"]))
    assert done.value.code == 2
    err = capsys.readouterr().err
    assert "/some/out.npz" in err and fix in err


def test_a_failed_multirun_job_survives_the_trip_back_from_a_worker_process():
    """joblib's process pool pickles a job's exception: its message and exit code must come back, not a TypeError."""
    import pickle

    from pipeline._entry import StageFailed

    back = pickle.loads(pickle.dumps(StageFailed("compiling failed\n  fix: install gcc", 2)))
    assert isinstance(back, StageFailed) and back.code == 2 and str(back) == "compiling failed\n  fix: install gcc"


def _wait_for_temp(folder: Path, proc, timeout: float = 120.0) -> None:
    t0 = time.time()
    while time.time() - t0 < timeout:
        if folder.is_dir() and any(p.name.startswith(".collect") and ".tmp" in p.name for p in folder.iterdir()):
            return
        if proc.poll() is not None:
            raise AssertionError(f"stage ended early: {proc.stderr.read()}")
        time.sleep(0.2)
    raise AssertionError("no temporary output appeared")


@pytest.mark.parametrize("sig, code", [(signal.SIGTERM, 143), (signal.SIGINT, 130)])
def test_sigterm_and_ctrl_c_leave_earlier_results_intact(tmp_path, sig, code):
    folder = tmp_path / "data" / "planar2_train"
    folder.mkdir(parents=True)
    (folder / "collect.mcap").write_bytes(b"earlier result")
    proc = gpmpc("collect", "experiment=planar2_train", "experiment.duration=600", tmp=tmp_path, wait=False)
    _wait_for_temp(folder, proc)
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == code and "earlier outputs are left intact" in err
    assert (folder / "collect.mcap").read_bytes() == b"earlier result"
    assert sorted(p.name for p in folder.iterdir()) == ["collect.mcap"]  # no temporary file left


def test_after_kill_9_the_next_run_removes_the_litter(tmp_path):
    folder = tmp_path / "data" / "planar2_train"
    proc = gpmpc(
        "collect", "experiment=planar2_train", "experiment.duration=600", "paths.variant=_k", tmp=tmp_path, wait=False
    )
    _wait_for_temp(folder, proc)
    proc.kill()
    proc.wait()
    left = [p for p in folder.iterdir() if ".tmp" in p.name]
    assert left  # a killed writer cannot clean up ...
    out = gpmpc("collect", "experiment=planar2_train", "experiment.duration=0.05", "paths.variant=_k", tmp=tmp_path)
    assert out.returncode == 0, out.stderr
    assert not any(p.exists() for p in left)  # ... the next write of the same target does


def test_stale_temps_of_live_writers_are_kept(tmp_path):
    target = tmp_path / "t.csv"
    mine = temp_path_for(target)
    mine.write_text("in progress")
    dead = target.with_name(".t.csv.999999999-abc.tmp.csv")
    dead.write_text("left by a killed writer")
    assert remove_stale_temps(target) == [dead] and mine.exists()
    atomic_write_text(target, "done")
    assert target.read_text() == "done"


@pytest.mark.parametrize("sig, code", [(signal.SIGTERM, 143), (signal.SIGINT, 130)])
def test_an_interrupt_a_library_turns_into_its_own_error_still_exits_as_interrupted(sig, code, capsys):
    """OmegaConf, cut short by Ctrl-C mid-access, raised its own error (seen: exit 1 and a bogus config error)."""
    from pipeline._entry import run_stage

    def stage(_cfg):
        try:
            os.kill(os.getpid(), sig)
        except BaseException as err:  # what a library may do with the interrupt
            raise AttributeError("'NoneType' object has no attribute '_invalidate_flags_cache'") from err

    with pytest.raises(SystemExit) as done:
        run_stage("tabulate", stage, compose_cfg(["experiment=planar2_train"]))
    assert done.value.code == code
    assert "earlier outputs are left intact" in capsys.readouterr().err


def test_a_grouped_stage_that_fails_late_leaves_every_earlier_output(tmp_path, capsys):
    """aggregate wrote runs.csv, then refused aggregate.by: with grouped=True none of its outputs is replaced."""
    from gpmpc.atomic import atomic_write_text
    from gpmpc.errors import ConfigError
    from pipeline._entry import run_stage

    (tmp_path / "runs.csv").write_text("earlier")

    def stage(_cfg):
        atomic_write_text(tmp_path / "runs.csv", "new")
        atomic_write_text(tmp_path / "summary.csv", "new")
        raise ConfigError("aggregate.by", "unknown column 'bogus'", "choose a column of runs.csv")

    with pytest.raises(SystemExit) as done:
        run_stage("aggregate", stage, compose_cfg(["experiment=planar2_train"]), grouped=True)
    assert done.value.code == 2 and "aggregate.by" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["runs.csv"]
    assert (tmp_path / "runs.csv").read_text() == "earlier"


@pytest.mark.parametrize(
    "override, field, near",
    [("gp.methd=svgp", "gp.methd", "method"), ("controller.mpc.horizn=5", "controller.mpc.horizn", "horizon")],
)
def test_a_mistyped_key_without_plus_gets_the_nearest_name(override, field, near):
    from gpmpc.stages.command_line import check_command_line

    with pytest.raises(ConfigError) as err:
        check_command_line(["experiment=planar2_train", override])
    assert err.value.field == field and f"did you mean '{near}'" in err.value.fix


@pytest.mark.parametrize(
    "override, field",
    [
        ("eval_on=planar2_train", "eval_on"),  # "held-out" RMSE on the training data
        ("train_collect_variants=[_z,_z]", "train_collect_variants"),  # one log counted twice
    ],
)
def test_training_on_its_own_held_out_set_or_one_log_twice_is_refused(override, field, tmp_path):
    from gpmpc.stages import train

    with pytest.raises(ConfigError) as err:
        train.run(compose_cfg(["experiment=planar2_train", override], tmp_path))
    assert err.value.field == field


def test_renaming_the_chosen_experiment_is_refused(tmp_path):
    out = gpmpc("collect", "experiment=planar2_train", "experiment.name=planar2_test", tmp=tmp_path)
    assert out.returncode == 2 and "experiment.name" in out.stderr and "experiment=planar2_test" in out.stderr
    assert not (tmp_path / "data").exists()


def test_a_sweep_with_one_bad_job_runs_the_others_and_exits_2_without_a_traceback(tmp_path):
    sweep = ("-m", "experiment=planar2_train", "experiment.duration=0.05,-1", f"hydra.sweep.dir={tmp_path / 'sw'}")
    out = gpmpc("collect", *sweep, "paths.variant=_d${experiment.duration}", tmp=tmp_path)
    assert out.returncode == 2, out.stderr
    assert "Traceback" not in out.stderr and "experiment.duration" in out.stderr and "index.jsonl" in out.stderr
    assert (tmp_path / "data" / "planar2_train" / "collect_d0.05.mcap").is_file()  # the good job ran


def test_per_controller_bench_maps_take_new_entries_with_plus():
    from gpmpc.stages.command_line import check_command_line

    check_command_line(["bench=solver", "+bench.reference_scale.linear_mpc=1.6", "+bench.systems.nmpc=[ur10e]"])


def test_a_folder_in_place_of_a_gp_artifact_is_named_as_such(tmp_path):
    from gpmpc.errors import ArtifactError
    from gpmpc.gp.artifact import load_gp

    (tmp_path / "gp_svgp.npz").mkdir()
    with pytest.raises(ArtifactError, match="is a folder"):
        load_gp(tmp_path / "gp_svgp.npz")


def test_a_simulation_driven_unstable_is_named_with_its_step(tmp_path):
    """collect.excitation_std=1e6 made the state non-finite; it was reported as "non-finite value in initial state
    x0"."""
    from gpmpc.errors import NumericalError
    from gpmpc.stages import rollout

    cfg = compose_cfg(["experiment=planar2_train", "collect.excitation_std=1e6", "experiment.duration=0.2"], tmp_path)
    with pytest.raises(NumericalError, match="became non-finite at step") as err:
        rollout.run_collect(cfg)
    assert "collect.excitation_std" in err.value.fix
    assert not (tmp_path / "data" / "planar2_train" / "collect.mcap").exists()


def test_a_config_dir_file_that_is_no_yaml_is_exit_2_without_a_traceback(tmp_path):
    (tmp_path / "conf" / "experiment").mkdir(parents=True)
    (tmp_path / "conf" / "experiment" / "broken.yaml").write_text("a: [1, 2\nb: :\n")
    out = gpmpc("collect", "--config-dir", str(tmp_path / "conf"), "experiment=broken", tmp=tmp_path)
    assert out.returncode == 2 and "broken.yaml" in out.stderr and "Traceback" not in out.stderr
