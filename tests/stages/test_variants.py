"""Outputs keyed by their config (gpmpc/stages/variants.py): overrides never land on the default paths, each stage
keys what it depends on, tabulate refuses a log recorded with another config, and the Deviations entries are valid."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from omegaconf import OmegaConf

from gpmpc.errors import ConfigError
from gpmpc.resources import conf_dir
from gpmpc.stages import common, report, rollout, tabulate
from gpmpc.stages.variants import check_collect_controller, checked_suffix, stage_diff
from tests.conftest import EXPERIMENTS, compose_cfg, tabulate_only

from .test_known_answers import T, _write_run


def paths(*overrides: str) -> tuple[Path, Path, Path]:
    cfg = compose_cfg(["experiment=planar2_test", "controller=gp_mpc", *overrides])
    src = str(cfg.experiment.gp_source)
    return common.collect_log_path(cfg, src), common.gp_artifact_path(cfg, src), common.evaluation_log_path(cfg)


def test_defaults_keep_the_plain_paths():
    assert [p.name for p in paths()] == ["collect.mcap", "gp_svgp.npz", "gp_mpc.mcap"]


def test_readme_example_does_not_overwrite_the_table_row():
    """`gpmpc evaluate experiment=planar2_test controller=gp_mpc controller.mpc.epsilon=0.01` (README)."""
    collect, gp, ev = paths("controller.mpc.epsilon=0.01")
    assert (collect.name, gp.name) == ("collect.mcap", "gp_svgp.npz")  # it reads the default GP
    assert ev.name.startswith("gp_mpc_cfg") and ev.name != "gp_mpc.mcap"


@pytest.mark.parametrize(
    "override, keyed",
    [
        ("seed=1", (True, True, True)),  # everything depends on the seed
        ("gp.num_inducing=7", (False, True, True)),  # the GP and what uses it
        ("tuning.epsilon=0.01", (False, False, True)),  # a GP-MPC-only tuning value: not the collect log
        ("tuning.horizon=10", (True, True, True)),  # the collecting linear MPC uses it too
        ("sim.velocity_noise_std=0", (True, True, True)),
    ],
)
def test_each_stage_is_keyed_by_what_it_depends_on(override, keyed):
    got = tuple(p.stem not in ("collect", "gp_svgp", "gp_mpc") for p in paths(override))
    assert got == keyed


def test_same_overrides_give_the_same_variant_in_every_stage():
    cfg_train = compose_cfg(["experiment=planar2_train", "seed=3"])
    cfg_eval = compose_cfg(["experiment=planar2_test", "controller=gp_mpc", "seed=3"])
    assert common.gp_artifact_path(cfg_train) == common.gp_artifact_path(cfg_eval, "planar2_train")
    assert stage_diff(cfg_eval, "evaluate") == {"seed": 3}


def test_explicit_variant_is_used_as_given():
    assert [p.name for p in paths("paths.variant=_s1", "seed=1")] == [
        "collect_s1.mcap",
        "gp_svgp_s1.npz",
        "gp_mpc_s1.mcap",
    ]


def test_collect_refuses_another_controller_without_a_variant():
    check_collect_controller(compose_cfg(["experiment=space_task", "tuning.linear_mpc_jerk_weight=[0.1,0.1,0.1]"]))
    with pytest.raises(ConfigError, match="data-collection controller"):
        rollout.run_collect(compose_cfg(["experiment=planar2_train", "controller=nmpc"]))
    with pytest.raises(ConfigError, match="controller.mpc.horizon"):
        check_collect_controller(compose_cfg(["experiment=planar2_train", "controller.mpc.horizon=5"]))
    check_collect_controller(compose_cfg(["experiment=planar2_train", "controller=nmpc", "paths.variant=_n"]))


def test_run_metadata_records_variant_and_difference():
    meta = common.run_metadata(compose_cfg(["experiment=planar2_test", "controller=gp_mpc", "seed=2"]), "evaluate")
    assert meta["run"]["config_diff"] == {"seed": 2} and meta["run"]["variant"].startswith("_cfg")


def _hand_made(tmp, ctrl, *overrides):
    """A planar2_test run log written at the default path, with the config of ``overrides``."""
    at = compose_cfg(["experiment=planar2_test", f"controller={ctrl}"], tmp)
    cfg = compose_cfg(["experiment=planar2_test", f"controller={ctrl}", *overrides], tmp)
    t = np.arange(T + 1) * 0.01
    x = np.zeros((T + 1, 4))
    _write_run(
        common.evaluation_log_path(at),
        cfg,
        t,
        x[:, :2],
        x[:, 2:],
        {"q": x[:, :2], "qd": x[:, 2:]},
        x[1:],
        np.zeros(T, bool),
    )


def test_tabulate_refuses_a_log_recorded_with_another_config(tmp_path):
    _hand_made(tmp_path, "linear_mpc")
    _hand_made(tmp_path, "gp_mpc", "controller.mpc.epsilon=0.01")  # e.g. copied onto the default path
    only = tabulate_only("planar2_test")
    plan = ["tabulate.experiments.planar2_test=[linear_mpc,gp_mpc]"]
    with pytest.raises(ConfigError, match="controller.mpc.epsilon"):
        tabulate.run(compose_cfg([*only, *plan], tmp_path))
    out = tabulate.run(compose_cfg([*only, *plan, "tabulate.allow_config_mismatch=true"], tmp_path))
    assert out["mismatches"] == [
        {"experiment": "planar2_test", "controller": "gp_mpc", "fields": ["controller.mpc.epsilon"]}
    ]
    rows = out["table"].set_index(["controller", "source"])
    assert ("gp_mpc", "gpmpc (config differs)") in rows.index and ("linear_mpc", "gpmpc") in rows.index


@pytest.mark.parametrize("experiment", EXPERIMENTS)
def test_every_deviation_entry_names_a_field_and_the_file_that_sets_it(experiment):
    cfg = OmegaConf.to_container(compose_cfg([f"experiment={experiment}"]), resolve=True)
    table = report.collect_deviations({experiment: cfg})
    root = conf_dir().parent
    for row in table.itertuples():
        file = root / row.file.split(" ")[0]
        assert file.exists(), row.file
        assert row.field.rsplit(".", 1)[-1] + ":" in file.read_text(), (row.file, row.field)
        assert row.thesis and row.reason


def test_a_deviation_entry_with_an_unknown_field_is_refused():
    cfg = {
        "experiment": {"name": "x", "deviations": [{"field": "robot.nope", "file": "f", "thesis": "t", "reason": "r"}]}
    }
    with pytest.raises(ConfigError, match="robot.nope"):
        report.collect_deviations({"x": cfg})


def test_a_knob_added_later_with_a_null_default_leaves_earlier_runs_valid():
    from gpmpc.stages.variants import ABSENT, leaf_diff

    assert leaf_diff({"a": 1}, {"a": 1, "new_knob": None}) == {}
    assert leaf_diff({"a": 1, "new_knob": None}, {"a": 1}) == {}
    assert leaf_diff({"a": 1}, {"a": 1, "new_knob": 0.5}) == {"new_knob": ABSENT}
    assert leaf_diff({"a": [1, 2]}, {"a": [1, 3]}) == {"a": [1, 2]}


@pytest.mark.parametrize("bad", ["/../../../tmp/escape", "_a/b", "_a\\b", "..", "_r..1", "_a b", "_ü"])
def test_a_variant_that_could_leave_its_folder_is_refused(bad, tmp_path):
    with pytest.raises(ConfigError) as err:
        checked_suffix(bad, "paths.variant")
    assert err.value.field == "paths.variant"
    cfg = compose_cfg(["experiment=planar2_train", f"paths.variant={bad!r}".replace("'", '"')], tmp_path)
    with pytest.raises(ConfigError):
        common.collect_log_path(cfg)


@pytest.mark.parametrize("good", ["", "_s0", "_multi_online_r3", "_lr0.01", "_a=1,b=-2", "_x+1"])
def test_ordinary_variants_pass(good):
    assert checked_suffix(good, "paths.variant") == good
