"""A short end-to-end pipeline run with tiny settings, and the bad inputs of the spine issue."""

from __future__ import annotations

import json
import math
import shutil

import numpy as np
import pandas as pd
import pytest

from gpmpc.errors import ArtifactError, ConfigError, LogError, MissingInputError, NonFiniteDataError, RunFailedError
from gpmpc.logs.reader import read_log
from gpmpc.stages import bench, bench_gp, common, rollout, tabulate, train
from tests.conftest import compose_cfg, run_overrides, tabulate_only

TINY = [
    "experiment.duration=0.4",
    "gp.iterations=40",
    "gp.log_every=10",
    "progress_every=0",
    "controller.mpc.codegen.enabled=false",
    "bench.controllers.gp_mpc.mpc.codegen.enabled=false",
]  # no gcc
PLANAR_ONLY = tabulate_only("planar2_train", "planar2_test")


def out_path(kind: str, tmp, exp: str, ctrl: str | None = None, extra: tuple[str, ...] = ()):
    """Where a stage run with TINY (+ extra) writes: the variant its overrides key (gpmpc.stages.variants)."""
    cfg = compose_cfg([f"experiment={exp}", *([f"controller={ctrl}"] if ctrl else []), *TINY, *extra], tmp)
    fn = {
        "collect": common.collect_log_path,
        "gp": common.gp_artifact_path,
        "train_log": common.gp_training_log_path,
        "eval": common.evaluation_log_path,
    }[kind]
    return fn(cfg)


@pytest.fixture(scope="module")
def pipeline_dir(tmp_path_factory):
    """collect (train + test) -> train -> evaluate x4 -> tabulate, all with tiny settings."""
    tmp = tmp_path_factory.mktemp("pipeline")
    for exp in ("planar2_train", "planar2_test"):
        rollout.run_collect(compose_cfg([f"experiment={exp}", *TINY], tmp))
    train.run(compose_cfg(["experiment=planar2_train", *TINY], tmp))
    for exp in ("planar2_train", "planar2_test"):
        for ctrl in ("linear_mpc", "gp_mpc"):
            rollout.run_evaluate(compose_cfg([f"experiment={exp}", f"controller={ctrl}", *TINY], tmp))
    out = tabulate.run(compose_cfg([*TINY, *PLANAR_ONLY, run_overrides(TINY)], tmp))
    return tmp, out


def test_pipeline_writes_every_output(pipeline_dir):
    tmp, out = pipeline_dir
    for exp in ("planar2_train", "planar2_test"):
        assert out_path("collect", tmp, exp).exists()
        for ctrl in ("linear_mpc", "gp_mpc"):
            assert out_path("eval", tmp, exp, ctrl).exists()
    assert out_path("gp", tmp, "planar2_train").exists()
    assert out_path("train_log", tmp, "planar2_train").exists()
    assert not (tmp / "data/planar2_train/collect.mcap").exists()  # overrides never land on the default paths
    table = pd.read_csv(tmp / "results/tables.csv")
    assert list(table.columns[: len(tabulate.COLUMNS)]) == tabulate.COLUMNS  # new columns go at the end
    assert "qp_failure_share" in table.columns and "rmse_q_ratio" in table.columns
    ours = table[table.source == "gpmpc"]
    assert len(ours) == 4 and set(table.source) == {"gpmpc", "thesis"}
    assert np.all(np.isfinite(ours[["rmse_q", "rmse_p", "rmse_pred", "t_solver_median_ms"]].to_numpy()))
    assert "| experiment | controller | source |" in (tmp / "results/tables.md").read_text()
    assert {p.name for p in out["figures"]} >= {
        "tracking_error_planar2_train.png",
        "gp_disturbance_planar2_test.png",
        "solver_time_planar2_test.png",
        "gp_training_planar2_train.png",
    }


def test_collect_log_has_the_documented_channels_and_metadata(pipeline_dir):
    tmp, _ = pipeline_dir
    log = read_log(out_path("eval", tmp, "planar2_test", "gp_mpc"))
    assert {
        "/state/measured",
        "/reference",
        "/control/u",
        "/control/tau",
        "/prediction/one_step",
        "/gp/prediction",
        "/solver/stats",
    } <= set(log.topics)
    steps = 40
    assert len(log.topic("/control/u")) == steps and len(log.topic("/state/measured")) == steps + 1
    cfg = log.meta_json("run", "config")
    assert cfg["experiment"]["name"] == "planar2_test" and log.meta_json("run", "seed") == 0
    assert log.vector("/gp/prediction", "var").min() >= 0


def test_same_config_gives_the_same_log_up_to_timing(pipeline_dir, tmp_path):
    tmp, _ = pipeline_dir
    shutil.copytree(tmp / "data", tmp_path / "data")
    cfg = compose_cfg(["experiment=planar2_test", "controller=gp_mpc", *TINY], tmp_path)
    rollout.run_evaluate(cfg)
    a = read_log(out_path("eval", tmp, "planar2_test", "gp_mpc"))
    b = read_log(out_path("eval", tmp_path, "planar2_test", "gp_mpc"))
    for topic in a.topics:
        cols = [c for c in a.topics[topic].columns if not c.startswith("t_") or c == "t"]
        pd.testing.assert_frame_equal(a.topics[topic][cols], b.topics[topic][cols])


def test_train_without_collected_data_names_the_producer(tmp_path):
    with pytest.raises(MissingInputError, match="gpmpc collect experiment=planar2_train"):
        train.run(compose_cfg(["experiment=planar2_train", *TINY], tmp_path))


def test_gp_mpc_without_trained_gp_names_the_producer(tmp_path):
    with pytest.raises(MissingInputError, match="gpmpc train experiment=planar2_train"):
        rollout.run_evaluate(compose_cfg(["experiment=planar2_test", "controller=gp_mpc", *TINY], tmp_path))
    assert not (tmp_path / "results/planar2_test/gp_mpc.mcap").exists()


def test_wrong_shaped_gp_artifact_is_rejected(pipeline_dir, tmp_path):
    tmp, _ = pipeline_dir
    cfg = compose_cfg(["experiment=planar2_test", "controller=gp_mpc", *TINY], tmp_path)
    art = common.gp_artifact_path(cfg, "planar2_train")
    art.parent.mkdir(parents=True)
    with np.load(out_path("gp", tmp, "planar2_train")) as z:
        arrays = {k: z[k] for k in z.files}
    meta = json.loads(str(arrays["meta"]))
    meta["D"] = 4
    arrays["meta"] = np.array(json.dumps(meta))
    np.savez(art, **arrays)
    with pytest.raises(ArtifactError):
        rollout.run_evaluate(cfg)
    art.write_bytes(b"not an npz")
    with pytest.raises(ArtifactError):
        rollout.run_evaluate(cfg)
    assert not out_path("eval", tmp_path, "planar2_test", "gp_mpc").exists()


def test_truncated_log_is_reported_and_earlier_results_survive(pipeline_dir, tmp_path):
    tmp, _ = pipeline_dir
    shutil.copytree(tmp / "data", tmp_path / "data")
    log = out_path("collect", tmp_path, "planar2_train")
    log.write_bytes(log.read_bytes()[: log.stat().st_size // 2])
    art = out_path("gp", tmp_path, "planar2_train")
    before = art.read_bytes()
    with pytest.raises(LogError):
        train.run(compose_cfg(["experiment=planar2_train", *TINY], tmp_path))
    assert art.read_bytes() == before


def test_nan_in_collected_data_names_the_sample(pipeline_dir, tmp_path, monkeypatch):
    tmp, _ = pipeline_dir
    log = read_log(out_path("collect", tmp, "planar2_train"))
    log.topics["/control/u"].loc[7, "u_1"] = math.nan
    with pytest.raises(NonFiniteDataError, match="index 7"):
        train.dataset_from_log(log, 0.01)


def test_bench_writes_records_with_the_required_keys(pipeline_dir, tmp_path):
    tmp, _ = pipeline_dir
    shutil.copytree(tmp / "data", tmp_path / "data")
    skip = "bench.skip=[nmpc,nmpc_hpipm,gp_mpc_hpipm]"  # the baselines: tests/stages/test_bench_solver.py
    out = bench.run(compose_cfg(["experiment=planar2_train", skip, *TINY], tmp_path))
    recs = json.loads((tmp_path / "results/bench/solver.json").read_text())
    assert [r["controller"] for r in recs] == ["linear_mpc", "gp_mpc"] == [r["controller"] for r in out["records"]]
    for key in (
        "system",
        "controller",
        "horizon",
        "qp_solver",
        "t_total_median_ms",
        "t_total_p99_ms",
        "t_total_max_ms",
        "t_prep_median_ms",
        "t_feedback_median_ms",
        "qp_iter_median",
        "compile_s",
        "failures",
    ):
        assert key in recs[0]


def test_bench_gp_on_a_collect_log_takes_evenly_spaced_samples(pipeline_dir, tmp_path):
    """A collect log as GP benchmark data set: its own sampling time (run metadata), max_samples evenly spaced."""
    tmp, _ = pipeline_dir
    src = out_path("collect", tmp, "planar2_train")
    full = train.dataset_from_log(read_log(src), 0.01)
    cfg = compose_cfg(
        [
            "bench=gp",
            "bench.datasets=[planar2_train]",
            "bench.compare=[vfe]",
            "bench.max_samples=20",
            "bench.folds=2",
            "bench.num_inducing=4",
            "bench.baseline_iterations=0",
            "bench.methods.vfe.iterations=10",
            "sim.control_period=0.5",
            *TINY[:4],
        ],
        tmp_path,
    )
    dst = common.collect_log_path(cfg, "planar2_train")  # this config's own variant of the data set
    dst.parent.mkdir(parents=True)
    shutil.copy(src, dst)
    data = bench_gp._bench_dataset(cfg, "planar2_train")
    idx = np.unique(np.linspace(0, full.num_samples - 1, 20).round().astype(int))
    assert data.num_samples == 20 < full.num_samples
    np.testing.assert_array_equal(data.Z, full.Z[idx])  # the log's 10 ms, not this config's sim.control_period
    np.testing.assert_array_equal(data.Y, full.Y[idx])
    bench.run(cfg)
    rec = json.loads((tmp_path / "results/bench/gp_training.json").read_text())[0]
    assert (rec["dataset"], rec["n_train"], rec["n_inputs"], rec["n_outputs"]) == ("planar2_train", 20, 6, 2)


def test_infeasible_qp_inside_a_run_is_logged_and_its_failure_share_sets_the_exit_status(tmp_path):
    over = [
        "experiment=planar2_train",
        "experiment.duration=0.2",
        # a start inside the limits that cannot stop before the position bound: q1 starts 0.005 rad below it at
        # 0.09 rad/s and may brake at 1e-3 rad/s^2 (a start outside the limits is refused at once)
        "experiment.qd0=[0.09,0.0]",
        "robot.limits.q_max=[0.18,3.14]",
        "robot.limits.qd_max=[0.1,0.1]",
        "robot.limits.qdd_max=[0.001,1.0]",
        "progress_every=0",
    ]
    cfg = compose_cfg(over, tmp_path)
    with pytest.raises(RunFailedError) as err:  # more than max_qp_failure_share (5 %) of the steps failed
        rollout.run_evaluate(cfg)
    assert err.value.exit_code == 3 and err.value.share > 0.05
    log = read_log(common.evaluation_log_path(cfg))  # the run is logged all the same, with its summary
    stats = log.topic("/solver/stats")
    assert log.meta_json("summary", "qp_failures") == stats["failed"].sum() > 0
    assert log.meta_json("summary", "qp_failure_share") == pytest.approx(err.value.share)
    assert (stats.loc[stats["failed"], "status"] != "solved").all()
    out = rollout.run_evaluate(compose_cfg([*over, "max_qp_failure_share=1.0"], tmp_path))
    assert out["failures"] == stats["failed"].sum()


def test_exact_gp_too_large_for_the_ocp_is_refused(pipeline_dir, tmp_path):
    tmp, _ = pipeline_dir
    shutil.copytree(tmp / "data", tmp_path / "data")
    train.run(compose_cfg(["experiment=planar2_train", "gp=exact", *TINY, "gp.iterations=2"], tmp_path))
    cfg = compose_cfg(
        [
            "experiment=planar2_test",
            "controller=gp_mpc",
            "gp=exact",
            "controller.max_gp_support=10",
            *TINY,
            "gp.iterations=2",
        ],
        tmp_path,
    )
    with pytest.raises(ConfigError, match="controller.max_gp_support"):
        rollout.run_evaluate(cfg)
