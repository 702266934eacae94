"""Names of code in a config (``_target_``, logging classes): only what gpmpc ships, checked before Hydra runs."""

import subprocess
import sys
from pathlib import Path

import pytest
from hydra.core.override_parser.overrides_parser import OverridesParser
from omegaconf import OmegaConf

from gpmpc.errors import ConfigError
from gpmpc.stages.code_targets import check_config_targets, check_override_targets, check_tree_targets
from tests.conftest import compose_cfg

ROOT = Path(__file__).resolve().parents[2]


def _overrides(*lines: str):
    return OverridesParser.create().parse_overrides(list(lines))


@pytest.mark.parametrize(
    "line, field",
    [
        ("+hydra.callbacks.x._target_=torch.ops.load_library", "hydra.callbacks.x._target_"),
        ("+hydra.callbacks.x={_target_: numpy.ctypeslib.load_library}", "hydra.callbacks.x._target_"),
        ("controller.mpc._target_=builtins.dict", "controller.mpc._target_"),
        ("controller.mpc._target_=gpmpc.control.nmpc.NMPC,os.system", "controller.mpc._target_"),  # a sweep
        ("controller.mpc._target_='${oc.env:TARGET}'", "controller.mpc._target_"),  # could resolve to anything
        ("hydra.job_logging.handlers.console.class=evil.Handler", "hydra.job_logging.handlers.console.class"),
        ("+hydra.callbacks.x._target_=hydra.utils.call", "hydra.callbacks.x._target_"),  # not a Hydra plugin
    ],
)
def test_overrides_that_name_foreign_code_are_refused(line, field):
    with pytest.raises(ConfigError) as err:
        check_override_targets(_overrides(line))
    assert err.value.field == field and "gpmpc loads no other code" in str(err.value)


def test_what_gpmpc_and_hydra_ship_passes():
    check_override_targets(_overrides("controller.mpc._target_=gpmpc.control.nmpc.NMPC", "seed=3", "+x.y=[1,2]"))
    for extra in ([], ["hydra/launcher=joblib"]):
        cfg = compose_cfg(["experiment=planar2_train", *extra])
        job = OmegaConf.to_container(cfg, resolve=False)
        check_config_targets(job)  # controller.mpc._target_ and the rest of conf/
    check_tree_targets({"callbacks": {"s": {"_target_": "gpmpc.stages.sweep_index.SweepIndex"}}}, "hydra")
    check_tree_targets({"launcher": {"_target_": "hydra_plugins.hydra_joblib_launcher.JoblibLauncher"}}, "hydra")
    check_tree_targets({"job_logging": {"handlers": {"c": {"class": "logging.StreamHandler"}}}}, "hydra")


def test_a_nested_target_in_a_config_file_is_found():
    with pytest.raises(ConfigError) as err:
        check_config_targets({"controller": {"mpc": {"limits": [{"_target_": "subprocess.run"}]}}})
    assert err.value.field == "controller.mpc.limits[0]._target_"


def test_the_command_line_refuses_a_callback_that_loads_code_before_it_runs(tmp_path):
    """A Hydra callback would run before the stage; the command line check stops it (exit 2, nothing run)."""
    marker = tmp_path / "ran"
    out = subprocess.run(
        [
            sys.executable, "-m", "gpmpc.cli", "collect", "experiment=planar2_train",
            "+hydra.callbacks.x._target_=os.mkdir", f"+hydra.callbacks.x._args_=[{marker}]",
            f"paths.data_dir={tmp_path / 'data'}", f"paths.results_dir={tmp_path / 'results'}",
        ],
        cwd=ROOT, capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert out.returncode == 2, out.stderr
    assert "hydra.callbacks.x._target_" in out.stderr and "Traceback" not in out.stderr
    assert not marker.exists() and not (tmp_path / "data").exists()


def test_a_gpmpc_name_that_does_not_import_is_a_config_error(tmp_path):
    from gpmpc.stages import common, rollout

    cfg = compose_cfg(
        ["experiment=planar2_test", "controller=linear_mpc", "controller.mpc._target_=gpmpc.control.linear_mpc.Nope"],
        tmp_path,
    )
    with pytest.raises(ConfigError) as err:
        rollout.build_controller(cfg, common.build_robot(cfg))
    assert err.value.field == "controller.mpc._target_" and "gpmpc.control.linear_mpc.Nope" in str(err.value)
