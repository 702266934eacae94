"""Null on the command line: refused (exit 2, naming the field) for a setting that needs a value, taken where conf/
says what null does (gpmpc/stages/conf_keys.py); a --config-dir experiment that lacks keys the stages read is refused
before a stage reads it."""

from __future__ import annotations

import pytest

from gpmpc.errors import ConfigError
from gpmpc.stages.command_line import check_command_line
from gpmpc.stages.conf_keys import conf_files, default_choices, nullable_paths, required_keys, scan_file
from gpmpc.stages.config_check import OPEN_MAPS, check_against_defaults
from tests.conftest import EXPERIMENTS, compose_cfg
from tests.test_faults import gpmpc

CONTROLLERS = ("linear_mpc", "gp_mpc", "nmpc")

#: (group choices, setting, what the error says it needs): each crashed its stage (float(None), int(None), ...) or,
#: for the booleans, was silently taken as false.
CRASHED = [
    # collect
    ((), "sim.dt", "a number (like 0.001)"),
    ((), "sim.control_period", "a number"),
    ((), "sim.velocity_noise_std", "a number"),
    ((), "tuning.horizon", "an integer (like 24)"),
    ((), "trajectory.a", "a number"),
    ((), "trajectory.omega", "a number"),
    ((), "trajectory.centre", "a list"),  # null means FK(q0) in lissajous3d.yaml only
    ((), "robot.ik_elbow", "an integer"),
    ((), "robot.prior_model.gravity", "a number"),
    ((), "experiment.duration", "a number"),
    ((), "experiment.q0_deg", "a list (like [10.0,75.0])"),
    ((), "experiment.qd0", "a list"),
    # train
    ((), "gp.num_inducing", "an integer"),
    ((), "gp.iterations", "an integer"),
    ((), "gp.learning_rate", "a number"),
    ((), "gp.noise_std_floor", "a number"),
    ((), "gp.log_every", "an integer"),
    ((), "gp.batch_size", "an integer"),
    (("gp=vfe",), "gp.jitter", "a number"),
    ((), "gp.final_lr_fraction", "a number"),
    ((), "gp.natgrad_step", "a number"),
    # evaluate
    (("controller=gp_mpc",), "controller.mpc.hpipm.hpipm.iter_max", "an integer"),
    (("controller=gp_mpc",), "controller.mpc.codegen.flags", "a list"),
    (("controller=gp_mpc",), "tuning.epsilon", "a number"),
    (("controller=gp_mpc",), "controller.max_gp_support", "an integer"),
    # cv
    ((), "cv.folds", "an integer"),
    # booleans, taken as false
    (("controller=gp_mpc",), "controller.mpc.tighten", "true or false"),
    (("controller=gp_mpc",), "controller.mpc.include_process_noise", "true or false"),
    (("controller=gp_mpc",), "controller.mpc.codegen.enabled", "true or false"),
    (("controller=linear_mpc",), "controller.mpc.codegen.enabled", "true or false"),
]


@pytest.mark.parametrize("groups, field, needs", CRASHED, ids=[f"{g[0] if g else ''}{f}" for g, f, _ in CRASHED])
def test_null_for_a_setting_that_needs_a_value_is_refused_naming_it(groups, field, needs):
    with pytest.raises(ConfigError) as err:
        check_command_line(["experiment=planar2_train", *groups, f"{field}=null"])
    assert err.value.field == field
    assert f"needs {needs}" in err.value.problem and "got null" in err.value.problem
    assert f"give a value: {field}=" in err.value.fix or f"give a value: '{field}=" in err.value.fix


@pytest.mark.parametrize("groups, field, needs", CRASHED[:4] + CRASHED[-3:])
def test_the_in_stage_check_refuses_them_too(groups, field, needs):
    """check_against_defaults without the run's choices (those of the experiment are taken) refuses them as well."""
    reference = compose_cfg(["experiment=planar2_train", *groups])
    with pytest.raises(ConfigError) as err:
        check_against_defaults(compose_cfg(["experiment=planar2_train", *groups, f"{field}=null"]), reference)
    assert err.value.field == field and f"needs {needs}" in err.value.problem


#: (experiment, group choices, setting): null documented in conf/ (or the default is null, or a mapping).
DOCUMENTED = [
    ("planar2_train", ("controller=nmpc",), "controller.mpc.codegen.split_instructions"),  # null: never split
    ("planar2_train", ("controller=nmpc",), "controller.mpc.codegen.unit_lines"),  # null: one unit
    ("ur10e_joint", ("controller=nmpc",), "controller.mpc.soft_state"),  # null: hard q/qd bounds
    ("ur10e_joint", ("controller=gp_mpc",), "controller.mpc.soft_state"),
    ("ur10e_joint", ("controller=gp_mpc",), "controller.mpc.jerk_weight"),  # null = none
    ("planar2_train", ("controller=gp_mpc",), "controller.mpc.codegen.cache_dir"),
    ("planar2_train", ("controller=gp_mpc",), "controller.mpc.variance_gate"),
    ("ur10e_task", ("controller=gp_mpc",), "controller.mpc.task_space"),  # a mapping
    ("ur10e_task", (), "tuning.task_space"),
    ("ur10e_joint", (), "tuning.soft_state"),  # fed into controller.mpc.soft_state (documented there)
    ("planar2_train", (), "tuning.jerk_weight"),  # null = no jerk cost (its default)
    ("ur10e_joint", (), "tuning.jerk_weight"),  # documented in conf/tuning/ur10e_joint.yaml
    ("space_task", ("controller=gp_mpc",), "tuning.jerk_weight"),  # fed into controller.mpc.jerk_weight
    ("space_task", (), "trajectory.centre"),  # lissajous3d: FK(q0)
    ("ur10e_task", (), "experiment.collect_duration"),  # null = duration
    ("ur10e_lab_joint", (), "robot.prior_gravity"),
    ("ur10e_lab_joint", (), "sim.speedj_acceleration"),
    ("ur10e_lab_joint", (), "sim.coulomb_friction"),
    ("ur10e_joint", (), "gp.lengthscale_prior_std"),  # gp=vfe: null = type-II ML (a continuation comment line)
    ("planar2_train", (), "gp.num_threads"),  # null = all cores
    ("planar2_train", (), "cv.methods.vfe.lengthscale_prior_std"),  # gp/vfe.yaml mounted at cv.methods.vfe
    ("study_planar2", (), "trajectory.input_check_dt"),
    ("planar2_train", (), "eval_on"),
    ("planar2_train", (), "study.baseline_variant"),
    ("planar2_train", ("bench=gp",), "bench.reference"),
    ("planar2_train", ("controller=gp_mpc",), "controller.mpc.codegen"),  # a mapping: null is "none of these"
    ("planar2_train", (), "tabulate.reference_table"),  # no thesis rows
    ("planar2_train", ("controller=gp_mpc",), "controller.mpc.codegen.split_instructions"),
    ("planar2_train", ("controller=gp_mpc",), "controller.mpc.codegen.unit_lines"),
    ("ur10e_lab_joint", (), "sim.command_latency"),
]


@pytest.mark.parametrize("experiment, groups, field", DOCUMENTED)
def test_null_where_conf_documents_it_is_taken(experiment, groups, field):
    check_command_line([f"experiment={experiment}", *groups, f"{field}=null"])


@pytest.mark.parametrize("experiment", EXPERIMENTS)
def test_every_shipped_composition_passes_the_check_unchanged(experiment):
    for controller in CONTROLLERS:  # the command-line check, with the run's group choices
        check_command_line([f"experiment={experiment}", f"controller={controller}"])
    cfg = compose_cfg([f"experiment={experiment}", "controller=gp_mpc"])  # the in-stage one, choices derived
    check_against_defaults(cfg, cfg)


def test_the_rule_reads_comments_precisely(tmp_path):
    """Own-line comments with their aligned continuation lines and the block directly above at the key's own
    indentation count; a comment elsewhere (another key's, a blank line between) does not."""
    (tmp_path / "grp").mkdir()
    (tmp_path / "grp" / "opt.yaml").write_text(
        "a: 1        # first line\n"
        "            # null: off (continues a's comment)\n"
        "b: 2\n"
        "# null: documents c\n"
        "c: 3\n"
        "# null: not d's (a blank line follows)\n"
        "\n"
        "d: 4\n"
        "sub:\n"
        "  # null: documents sub.e\n"
        "  e: 5\n"
        '  f: "x # null"  # a string: no comment in it\n'
        "  g: 7\n"
        "  # null here sits at another indentation than h\n"
        "h: 8\n"
        "k: null\n"
        "i: ${grp.c}\n"
        "j: ${oc.select:grp.b,null}\n"
    )
    f = scan_file(tmp_path / "grp" / "opt.yaml", tmp_path)
    assert f.documented == {"grp.a", "grp.c", "grp.sub.e"}
    assert f.nulls == {"grp.k"} and f.select_feeds == {"grp.b"} and f.plain_feeds == (("grp.i", "grp.c"),)


def test_packages_map_files_to_config_paths(tmp_path):
    (tmp_path / "experiment").mkdir()
    (tmp_path / "hydra" / "launcher").mkdir(parents=True)
    (tmp_path / "experiment" / "x.yaml").write_text(
        "# @package _global_\ndefaults:\n  - other\n  - override /sim: erk4\nsim:\n  dt: null\n"
    )
    (tmp_path / "hydra" / "launcher" / "l.yaml").write_text("k: null  # null: none\n")
    files = {f.rel: f for f in conf_files(tmp_path)}
    assert files["experiment/x.yaml"].nulls == {"sim.dt"}
    experiment = files["experiment/x.yaml"]
    assert experiment.includes == ("other",) and experiment.choices == (("sim", "erk4"),)
    assert files["hydra/launcher/l.yaml"].documented == {"hydra.launcher.k"}


def test_documentation_of_another_option_of_the_group_does_not_count():
    trefoil = nullable_paths(default_choices("planar2_train"))
    lissajous3d = nullable_paths(default_choices("space_task"))
    assert "trajectory.centre" in lissajous3d and "trajectory.centre" not in trefoil


def test_every_experiment_must_set_what_the_stages_read():
    paths = {k.path for k in required_keys(OPEN_MAPS)["experiment"]}
    assert {"experiment.name", "experiment.duration", "experiment.q0_deg", "experiment.qd0"} <= paths


def test_a_deleted_required_key_is_refused():
    with pytest.raises(ConfigError) as err:
        check_command_line(["experiment=planar2_train", "~experiment.q0_deg"])
    assert err.value.field == "experiment.q0_deg" and "q0_deg: [" in err.value.fix


def test_null_through_the_real_command_line_is_exit_2_naming_the_field(tmp_path):
    tmp = tmp_path
    out = gpmpc("collect", "experiment=planar2_train", "experiment.duration=0.3", "sim.dt=null", tmp=tmp_path)
    assert out.returncode == 2, out.stderr
    assert "config field 'sim.dt': needs a number (like 0.001), got null" in out.stderr
    assert "give a value: sim.dt=0.001" in out.stderr and "Traceback" not in out.stderr
    out = gpmpc("evaluate", "experiment=planar2_train", "controller=gp_mpc", "controller.mpc.tighten=null", tmp=tmp)
    assert out.returncode == 2 and "config field 'controller.mpc.tighten': needs true or false" in out.stderr
    assert not (tmp_path / "data").exists() and not (tmp_path / "results").exists()


@pytest.mark.parametrize("header", ["# @package _global_\n", ""])
def test_a_config_dir_experiment_lacking_keys_is_exit_2_naming_them(tmp_path, header):
    (tmp_path / "conf" / "experiment").mkdir(parents=True)
    (tmp_path / "conf" / "experiment" / "my_exp.yaml").write_text(
        f"{header}experiment: {{name: my_exp, duration: 0.5}}\n"
    )
    out = gpmpc("collect", "--config-dir", str(tmp_path / "conf"), "experiment=my_exp", tmp=tmp_path)
    assert out.returncode == 2, out.stderr
    assert "Traceback" not in out.stderr and "not in struct" not in out.stderr
    assert "config field 'experiment." in out.stderr and "missing" in out.stderr
    if header:
        assert "experiment.q0_deg" in out.stderr
    assert not (tmp_path / "data").exists()
