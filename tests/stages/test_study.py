"""`gpmpc study` (issue 21): the summary of hand-made runs with known RMSEs equals its closed form (ratios per
reference, win rate, IQR, chatter ratio, QP failures, step time); missing and foreign logs are listed, not dropped;
a bad study setting is a ConfigError naming the field, exit 2 through the CLI; a log copied onto another variant's
name is a mismatch; with no usable run only missing.csv (with the commands that make the runs) is written and the
stage exits 2; the outputs are replaced together (a late error leaves the earlier ones)."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pandas as pd
import pytest
from omegaconf import OmegaConf

from gpmpc import closed_loop as ch
from gpmpc.errors import ConfigError
from gpmpc.logs.writer import LogWriter
from gpmpc.stages import common, study
from tests.conftest import compose_cfg

T = 50  # steps of a hand-made run
STEPS = np.sqrt((T + 1) / T)  # RMSE_q (6.3) of a unit offset held over the T + 1 samples of a run
SYSTEM = ["study.include=[planar2]", "study.n_references=4", "study.controllers=[linear_mpc,gp_mpc]"]
# the thesis variant only: every other variant scoped to a system outside include
SYSTEM += [f"++study.variant_scope.{v}.systems=[ur10e_joint]" for v in ("multi", "online", "multi_online")]
# seed -> (linear joint offset [RMSE_q = offset * STEPS], GP-MPC / linear RMSE ratio, GP-MPC RMSE_pred
# [linear: 1e-3], GP-MPC torque amplitude [linear: 1], GP-MPC failed steps, GP-MPC step time [ms; linear: 1]);
# GP-MPC's seed 3 is not run
RUNS = {
    0: (0.01, 0.5, 0.5e-3, 0.5, 0, 2.0),
    1: (0.02, 2.0, 1.0e-3, 3.0, 5, 4.0),
    2: (0.03, 0.8, 2.0e-3, 1.0, 10, 3.0),
    3: (0.04, None, None, None, None, None),
}


def _write(base, seed: int, rmse: float, d_pred: float, amp: float, n_failed: int, t_ms: float,
           logged_seed: int | None = None):  # fmt: skip
    """A study_planar2 run of ``base``'s controller: q = r + [rmse, 0] (so RMSE_q = rmse * STEPS), one-step
    prediction off by [d_pred, 0, 0, 0], tau alternating +-amp; its log records ``logged_seed`` (default: seed) as
    its reference seed."""
    cfg = OmegaConf.create(OmegaConf.to_container(base, resolve=False))
    cfg.trajectory.seed = seed if logged_seed is None else logged_seed
    cfg.paths.variant = f"_r{seed}"
    t = np.arange(T + 1) * 0.01
    ref = np.stack([np.sin(t), np.cos(t)], axis=1)
    q, qd = ref + [rmse, 0.0], np.zeros((T + 1, 2))
    x = np.hstack([q, qd])
    path = common.evaluation_log_path(cfg)
    with LogWriter(path, metadata=common.run_metadata(cfg, "evaluate")) as w:
        for k in range(T + 1):
            w.write(ch.T_MEASURED, t[k], {"k": k, "q": q[k], "qd": qd[k]})
            w.write(ch.T_REFERENCE, t[k], {"q": ref[k], "qd": qd[k]})
            if k < T:
                w.write(ch.T_PRED, t[k], {"x": x[k + 1] + [d_pred, 0.0, 0.0, 0.0]})
                w.write(ch.T_TAU, t[k], {"tau": [amp * (-1) ** k, 0.0]})
                failed = k < n_failed
                w.write(ch.T_SOLVER, t[k], {"t_prep_ms": 0.1, "t_feedback_ms": t_ms - 0.1, "t_total_ms": t_ms,
                                            "qp_iter": 1, "status": "failed" if failed else "solved",
                                            "failed": failed})  # fmt: skip
    return path


@pytest.fixture(scope="module")
def studied(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("study")
    lin, gp = (compose_cfg(["experiment=study_planar2", f"controller={c}"], tmp) for c in ("linear_mpc", "gp_mpc"))
    for seed, (rmse, ratio, d_pred, amp, n_failed, t_ms) in RUNS.items():
        # linear MPC's seed-3 log holds another reference's run (trajectory.seed 2): a mismatch, listed
        _write(lin, seed, rmse, 1e-3, 1.0, 0, 1.0, logged_seed=2 if seed == 3 else None)
        if ratio is not None:
            _write(gp, seed, rmse * ratio, d_pred, amp, n_failed, t_ms)
    out = study.run(compose_cfg(SYSTEM, tmp))
    return tmp, out


def test_summary_equals_its_closed_form(studied):
    tmp, out = studied
    table = pd.read_csv(tmp / "results/study/summary.csv")
    assert list(table.columns) == study.SUMMARY_COLUMNS
    table = table.set_index("controller")
    gp, lin = table.loc["gp_mpc"], table.loc["linear_mpc"]
    assert gp.system == "planar2" and gp.variant == "thesis" and gp.metric == "rmse_q"
    assert (gp.n_runs, gp.n_missing, gp.n_paired) == (3, 1, 3)
    assert (lin.n_runs, lin.n_missing, lin.n_paired) == (3, 1, 3)
    gp_rmse = STEPS * np.array([0.005, 0.04, 0.024])
    np.testing.assert_allclose(gp.rmse_median, 0.024 * STEPS, rtol=1e-5)
    np.testing.assert_allclose(gp.rmse_iqr, np.percentile(gp_rmse, 75) - np.percentile(gp_rmse, 25), rtol=1e-5)
    np.testing.assert_allclose(gp.rmse_iqr, (0.032 - 0.0145) * STEPS, rtol=1e-5)
    np.testing.assert_allclose(gp.rmse_ratio_to_linear_median, 0.8, rtol=1e-5)
    np.testing.assert_allclose(gp.rmse_ratio_to_linear_max, 2.0, rtol=1e-5)
    np.testing.assert_allclose(gp.win_rate_vs_linear, 2 / 3, rtol=1e-5)
    np.testing.assert_allclose(gp.rmse_pred_ratio_median, 1.0, rtol=1e-5)  # ratios 0.5, 1, 2
    np.testing.assert_allclose(gp.chatter_ratio_median, 1.0, rtol=1e-5)  # ratios 0.5, 3, 1
    np.testing.assert_allclose(gp.qp_failure_share, (0 + 5 + 10) / T / 3, rtol=1e-5)
    np.testing.assert_allclose(gp.t_step_median_ms, 3.0, rtol=1e-5)
    np.testing.assert_allclose(lin.rmse_median, 0.02 * STEPS, rtol=1e-5)
    assert lin.rmse_ratio_to_linear_median == 1.0 and lin.win_rate_vs_linear == 0.0


def test_per_run_rows_and_chatter(studied):
    _, out = studied
    runs = out["runs"].set_index(["controller", "seed"])
    np.testing.assert_allclose(runs.loc[("gp_mpc", 1), "rmse"], 0.04 * STEPS, rtol=1e-9)
    np.testing.assert_allclose(runs.loc[("gp_mpc", 1), "rmse_ratio"], 2.0, rtol=1e-9)
    np.testing.assert_allclose(runs.loc[("gp_mpc", 1), "chatter"], 6.0, rtol=1e-12)  # |(+3) - (-3)|
    np.testing.assert_allclose(runs.loc[("linear_mpc", 0), "chatter"], 2.0, rtol=1e-12)
    np.testing.assert_allclose(runs.loc[("gp_mpc", 0), "rmse_pred_ratio"], 0.5, rtol=1e-6)
    assert study.chatter(np.array([[1.0, 2.0], [4.0, 6.0]])) == 5.0


def test_missing_and_foreign_runs_are_listed(studied):
    tmp, out = studied
    missing = pd.read_csv(tmp / "results/study/missing.csv")
    rows = {(r.controller, int(r.seed)): r for r in missing.itertuples()}
    assert set(rows) == {("gp_mpc", 3), ("linear_mpc", 3)}
    assert rows[("gp_mpc", 3)].status == "missing"
    assert rows[("linear_mpc", 3)].status == "mismatch" and "trajectory.seed" in rows[("linear_mpc", 3)].error
    runs = pd.read_csv(tmp / "results/study/runs.csv")
    assert len(runs) == 8 and (runs.status == "ok").sum() == 6  # every expected run has a row
    for name in ("study_ratio_box.png", "study_ratio_cdf.png"):
        assert (tmp / "results/study" / name).stat().st_size > 0


def test_add_ratios_against_another_variant():
    runs = pd.DataFrame(
        [
            {
                "system": "s",
                "controller": c,
                "variant": v,
                "seed": 0,
                "status": "ok",
                "rmse": r,
                "rmse_pred": 1.0,
                "chatter": 1.0,
            }  # fmt: skip
            for c, v, r in [("linear_mpc", "a", 2.0), ("gp_mpc", "a", 1.0), ("gp_mpc", "b", 3.0)]
        ]
    )
    same = study.add_ratios(runs, "linear_mpc").set_index(["controller", "variant"])
    assert same.loc[("gp_mpc", "a"), "rmse_ratio"] == 0.5 and np.isnan(same.loc[("gp_mpc", "b"), "rmse_ratio"])
    other = study.add_ratios(runs, "linear_mpc", "a").set_index(["controller", "variant"])
    assert other.loc[("gp_mpc", "b"), "rmse_ratio"] == 1.5


@pytest.mark.parametrize(
    ("override", "field"),
    [
        ("study.n_references=0", "study.n_references"),
        ("study.baseline=mpc", "study.baseline"),
        ("study.variants.thesis=_r", "study.variants.thesis"),
        ("study.include=[mars]", "study.include"),
        ("study.baseline_variant=other", "study.baseline_variant"),
        ("study.systems.planar2=study_planar3", "study.systems.planar2"),
        ("+study.variant_scope.other={controllers: [gp_mpc]}", "study.variant_scope.other"),
        ("study.variant_scope.multi.controllers=[mpc]", "study.variant_scope.multi.controllers"),
        ("study.variant_scope.multi.systems=[mars]", "study.variant_scope.multi.systems"),
        ("study.controllers=[linear_mpc,foo_mpc]", "study.controllers"),  # not a file of conf/controller/
    ],
)
def test_bad_study_settings_name_the_field(override, field, tmp_path):
    cfg = compose_cfg([override], tmp_path)
    with pytest.raises(ConfigError) as err:
        study.plan_from_config(cfg.study)
    assert err.value.field == field


def test_a_variant_scope_limits_the_expected_runs(tmp_path):
    plan = study.plan_from_config(compose_cfg(["study.n_references=2"], tmp_path).study)
    runs = plan.expected(tmp_path)
    multi = {(r["system"], r["controller"]) for r in runs if r["variant"] == "multi"}
    assert multi == {("ur10e_joint", "gp_mpc"), ("planar2", "gp_mpc")}
    thesis = {(r["system"], r["controller"]) for r in runs if r["variant"] == "thesis"}
    assert len(thesis) == len(plan.systems) * len(plan.controllers)
    assert all(r["log"].endswith(f"gp_mpc_multi_r{r['seed']}.mcap") for r in runs if r["variant"] == "multi")


def test_bad_study_setting_exits_2_through_the_cli(tmp_path):
    proc = subprocess.run(
        [sys.executable, "-m", "gpmpc.cli", "study", "study.n_references=0", f"paths.results_dir={tmp_path}"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2, proc.stderr
    assert "study.n_references" in proc.stderr and "Traceback" not in proc.stderr


def test_study_settings_do_not_key_runs(tmp_path):
    from gpmpc.stages.variants import stage_variant

    base = compose_cfg(["experiment=study_planar2", "controller=gp_mpc"], tmp_path)
    other = compose_cfg(["experiment=study_planar2", "controller=gp_mpc", "study.n_references=5"], tmp_path)
    assert stage_variant(base, "evaluate") == stage_variant(other, "evaluate") == ""
    assert OmegaConf.select(base, "experiment.gp_variant") == ""
    keyed = compose_cfg(["experiment=study_planar2", "controller=gp_mpc", "trajectory.seed=3", "paths.variant=_r3"],
                        tmp_path)  # fmt: skip
    assert common.evaluation_log_path(keyed).name == "gp_mpc_r3.mcap"
    for cfg in (base, keyed):  # every seed's GP-MPC uses the GP of the training experiment's default run
        assert common.gp_source_path(cfg) == tmp_path / "data" / "planar2_train" / "gp_svgp.npz"


def test_an_unknown_controller_is_refused_naming_the_known_ones(tmp_path):
    with pytest.raises(ConfigError) as err:
        study.plan_from_config(compose_cfg(["study.controllers=[linear_mpc,foo_mpc]"], tmp_path).study)
    assert "foo_mpc" in err.value.problem and "gp_mpc" in err.value.fix and "nmpc" in err.value.fix


def test_a_log_copied_onto_another_variant_is_a_mismatch(studied):
    """gp_mpc_r0.mcap (thesis) copied to gp_mpc_multi_r0.mcap: its run records variant _r0, not _multi_r0."""
    tmp, _ = studied
    exp_dir = tmp / "results" / "study_planar2"
    copy = tmp / "copied" / "gp_mpc_multi_r0.mcap"  # beside the fixture's logs' folder, which the others read
    copy.parent.mkdir(exist_ok=True)
    copy.write_bytes((exp_dir / "gp_mpc_r0.mcap").read_bytes())
    record = {"system": "planar2", "experiment": "study_planar2", "controller": "gp_mpc", "seed": 0}
    row = study.read_run({**record, "variant": "multi", "log": str(copy)})
    assert row["status"] == "mismatch" and "variant '_r0' (expected '_multi_r0')" in row["error"], row
    assert study.read_run({**record, "variant": "thesis", "log": str(exp_dir / "gp_mpc_r0.mcap")})["status"] == "ok"


def test_missing_runs_name_the_command_that_makes_them(studied):
    tmp, _ = studied
    missing = pd.read_csv(tmp / "results/study/missing.csv").set_index("controller")
    assert missing.loc["gp_mpc", "command"] == (
        "gpmpc evaluate experiment=study_planar2 controller=gp_mpc trajectory.seed=3 paths.variant=_r3"
    )
    record = {"experiment": "study_planar2", "controller": "gp_mpc", "variant": "multi", "seed": 1,
              "log": "results/study_planar2/gp_mpc_multi_r1.mcap"}  # fmt: skip
    assert study.make_command(record).endswith("paths.variant=_multi_r1 experiment.gp_variant=_multi")


@pytest.mark.parametrize(
    "overrides",
    [SYSTEM, ["+study.systems.foo=planar2_test", "study.include=[foo]", "study.n_references=2"]],
    ids=["fresh-results", "system-without-runs"],
)
def test_no_usable_run_writes_missing_csv_only_and_exits_2(overrides, tmp_path, capsys):
    from pipeline._entry import run_stage

    out = tmp_path / "results" / "study"
    out.mkdir(parents=True)
    (out / "summary.csv").write_text("earlier")
    with pytest.raises(SystemExit) as done:
        run_stage("study", study.run, compose_cfg(overrides, tmp_path), grouped=True)
    err = capsys.readouterr().err
    assert done.value.code == 2 and "Traceback" not in err
    assert "no usable study runs" in err and "missing.csv" in err and "make study" in err
    assert sorted(p.name for p in out.iterdir()) == ["missing.csv", "summary.csv"]  # missing.csv outlives the group
    assert (out / "summary.csv").read_text() == "earlier"
    missing = pd.read_csv(out / "missing.csv")
    assert len(missing) and set(missing.status) == {"missing"}
    assert all(c.startswith("gpmpc evaluate experiment=") for c in missing.command)


def test_no_usable_run_exits_2_through_the_cli(tmp_path):
    args = ["study", "study.include=[planar2]", "study.n_references=1", f"paths.results_dir={tmp_path}"]
    proc = subprocess.run([sys.executable, "-m", "gpmpc.cli", *args], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2, proc.stderr
    assert "no usable study runs" in proc.stderr and "Traceback" not in proc.stderr
    assert (tmp_path / "study" / "missing.csv").is_file() and not (tmp_path / "study" / "runs.csv").exists()


def test_a_late_figure_error_leaves_every_earlier_output(studied, monkeypatch, capsys):
    from gpmpc.errors import GpmpcError
    from gpmpc.stages import figures_study
    from pipeline._entry import run_stage

    tmp, _ = studied
    out = tmp / "results" / "study_late"
    out.mkdir()
    (out / "runs.csv").write_text("earlier")

    def failing(runs, baseline, folder):  # the box plot is written, then the CDF fails
        figures_study.ratio_box(runs, baseline, folder / "study_ratio_box.png")
        raise GpmpcError("the CDF figure failed")

    monkeypatch.setattr(figures_study, "write_figures", failing)
    with pytest.raises(SystemExit) as done:
        run_stage("study", study.run, compose_cfg([*SYSTEM, f"study.out={out}"], tmp), grouped=True)
    assert done.value.code == 2 and "the CDF figure failed" in capsys.readouterr().err
    assert sorted(p.name for p in out.iterdir()) == ["runs.csv"] and (out / "runs.csv").read_text() == "earlier"


def test_the_study_stage_is_grouped(monkeypatch, tmp_path):
    import pipeline.study

    calls = []
    monkeypatch.setattr(pipeline.study, "run_stage", lambda *a, **k: calls.append((a, k)))
    pipeline.study.main.__wrapped__(compose_cfg([], tmp_path))
    assert calls and calls[0][0][:2] == ("study", "gpmpc.stages.study:run") and calls[0][1] == {"grouped": True}


def test_a_run_made_with_other_settings_is_a_mismatch_not_a_pair(tmp_path):
    """A baseline made with another horizon (recorded in its log) is not paired with the GP-MPC run of the same
    reference: listed as a mismatch naming the setting; with the check switched off it would be used."""
    lin, gp = (compose_cfg(["experiment=study_planar2", f"controller={c}"], tmp_path) for c in ("linear_mpc", "gp_mpc"))
    crippled = lin.copy()
    crippled.controller.mpc.horizon = 2
    for seed in range(2):
        _write(crippled if seed == 0 else lin, seed, 0.02, 1e-3, 1.0, 0, 1.0)
        _write(gp, seed, 0.01, 1e-3, 1.0, 0, 1.0)
    two = [o.replace("n_references=4", "n_references=2") for o in SYSTEM]
    runs = study.run(compose_cfg(two, tmp_path))["runs"].set_index(["controller", "seed"])
    assert runs.loc[("linear_mpc", 0), "status"] == "mismatch"
    assert "controller.mpc.horizon 2" in runs.loc[("linear_mpc", 0), "error"]
    assert runs.loc[("linear_mpc", 1), "status"] == "ok" and np.isnan(runs.loc[("gp_mpc", 0), "rmse_ratio"])
    unchecked = study.run(compose_cfg([*two, "study.config_checked_variants=[]"], tmp_path))["runs"]
    assert (unchecked.status == "ok").all()
