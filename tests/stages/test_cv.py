"""`gpmpc cv` (time-block K-fold CV, method comparison, M~ sweep) and `gpmpc train ... eval_on=` with tiny settings."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from gpmpc.control.double_integrator import exact_discretisation
from gpmpc.errors import ConfigError, MissingInputError
from gpmpc.gp import load_gp
from gpmpc.logs.writer import LogWriter
from gpmpc.stages import common, cv, train
from gpmpc.stages.gp_eval import eval_csv_path
from tests.conftest import compose_cfg

TINY = ["experiment.duration=0.4", "progress_every=0"]
TINY_GP = ["gp.iterations=10", "gp.log_every=5"]
TINY_CV = [
    "cv.folds=3",
    "cv.sweep_num_inducing=[3,6]",
    "cv.methods.fitc.iterations=10",
    "cv.methods.vfe.iterations=10",
    "cv.methods.svgp.iterations=20",
    "cv.methods.fitc.num_inducing=5",
    "cv.methods.vfe.num_inducing=5",
    "cv.methods.svgp.num_inducing=5",
]


def write_collect(path, cfg, steps: int, seed: int, ts: float = 0.01) -> None:
    """A collect log of a 2-joint double integrator with a smooth state-dependent disturbance (decoupled from the
    controllers: only the channels `gpmpc train` reads)."""
    rng = np.random.default_rng(seed)
    A, B = exact_discretisation(2, ts)
    x = np.zeros((steps + 1, 4))
    x[0] = rng.normal(size=4) * 0.3
    u = rng.normal(size=(steps, 2))
    for k in range(steps):
        d = np.array([np.sin(2 * x[k, 0]) + 0.3 * x[k, 2], np.cos(x[k, 1]) - 0.2 * u[k, 0]])
        x[k + 1] = A @ x[k] + B @ (u[k] + d) + 1e-4 * rng.normal(size=4)
    path.parent.mkdir(parents=True, exist_ok=True)
    with LogWriter(path, metadata=common.run_metadata(cfg, "collect")) as w:
        for k in range(steps + 1):
            w.write("/state/measured", k * ts, {"q": x[k, :2], "qd": x[k, 2:]})
            if k < steps:
                w.write("/control/u", k * ts, {"u": u[k]})


@pytest.fixture(scope="module")
def collected(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("cv")
    for seed, exp in enumerate(("planar2_train", "planar2_test")):
        cfg = compose_cfg([f"experiment={exp}", *TINY], tmp)
        write_collect(common.collect_log_path(cfg), cfg, 40, seed)
    return tmp


def collect_path(tmp, exp):
    """The collect log a run with TINY reads (its overrides key the variant, gpmpc.stages.variants)."""
    return common.collect_log_path(compose_cfg([f"experiment={exp}", *TINY], tmp))


def test_time_block_folds_are_contiguous_and_cover_everything():
    folds = cv.time_block_folds(11, 3)
    assert [f.tolist() for f in folds] == [[0, 1, 2, 3], [4, 5, 6, 7], [8, 9, 10]]
    for bad in (1, 12):
        with pytest.raises(ConfigError, match="cv.folds"):
            cv.time_block_folds(11, bad)


def test_cv_writes_both_studies(collected):
    tmp = collected
    out = cv.run(compose_cfg(["experiment=planar2_train", *TINY, *TINY_CV], tmp))
    methods = pd.read_csv(tmp / "results/planar2_train/cv_methods.csv")
    assert methods["method"].tolist() == ["fitc", "fitc", "vfe", "vfe", "svgp", "svgp"]
    assert methods["output"].tolist()[:2] == ["d1", "d2"]
    assert np.all(np.isfinite(methods[["rmse_mean", "rmse_std", "train_s_mean"]].to_numpy()))
    assert np.all(methods["rmse_mean"] > 0) and set(methods["folds"]) == {3}
    np.testing.assert_allclose(methods["train_s_per_output"], methods["train_s_mean"] / 2)
    folds = pd.read_csv(tmp / "results/planar2_train/cv_methods_folds.csv")
    assert len(folds) == 3 * 3 * 2 and sorted(set(folds["fold"])) == [0, 1, 2]
    assert set(folds["n_train"] + folds["n_test"]) == {40}
    # summary = mean over the fold rows
    grp = folds.groupby(["method", "output"], sort=False)["rmse"].mean().to_numpy()
    np.testing.assert_allclose(grp, methods["rmse_mean"].to_numpy())
    sweep = pd.read_csv(tmp / "results/planar2_train/cv_inducing.csv")
    assert sweep["num_inducing"].tolist() == [3, 3, 6, 6] and set(sweep["method"]) == {"vfe"}
    for study in ("methods", "inducing"):
        assert (tmp / f"results/figures/cv_{study}_planar2_train.png").stat().st_size > 1000
        assert out[study]["csv"].endswith(f"cv_{study}.csv")


def test_cv_bad_config_and_missing_log(collected, tmp_path):
    with pytest.raises(ConfigError, match="cv.studies"):
        cv.run(compose_cfg(["experiment=planar2_train", *TINY, "cv.studies=[nope]"], collected))
    with pytest.raises(ConfigError, match="cv.compare") as err:
        cv.run(
            compose_cfg(["experiment=planar2_train", *TINY, "cv.compare=[exactish]", "cv.studies=[methods]"], collected)
        )
    assert "unknown method 'exactish'" in err.value.problem and "['fitc', 'vfe', 'svgp']" in err.value.fix
    with pytest.raises(ConfigError, match="cv.folds"):
        cv.run(compose_cfg(["experiment=planar2_train", *TINY, "cv.folds=1"], collected))
    with pytest.raises(MissingInputError, match="gpmpc collect"):
        cv.run(compose_cfg(["experiment=planar2_train", *TINY], tmp_path))


@pytest.mark.parametrize("method", ["vfe", "fitc"])
def test_train_eval_on_reports_heldout_rmse(collected, method):
    tmp = collected
    cfg = compose_cfg(
        ["experiment=planar2_train", f"gp={method}", "eval_on=planar2_test", *TINY, *TINY_GP, "gp.num_inducing=5"], tmp
    )
    res = train.run(cfg)
    csv = pd.read_csv(eval_csv_path(cfg, "planar2_test"))
    assert csv["output"].tolist() == ["d1", "d2"] and set(csv["n"]) == {40}
    np.testing.assert_allclose(csv["rmse"], res["heldout"]["rmse"])
    model = load_gp(res["path"])
    assert model.method == method
    assert model.metadata["heldout"]["experiment"] == "planar2_test"
    np.testing.assert_allclose(model.metadata["heldout"]["rmse"], csv["rmse"])
    # the stored number is what the loaded model predicts on the other log
    from gpmpc.logs.reader import read_log

    other = train.dataset_from_log(read_log(collect_path(tmp, "planar2_test")), float(cfg.sim.control_period))
    mean, _ = model.predict(other.Z)
    np.testing.assert_allclose(np.sqrt(np.mean((mean - other.Y) ** 2, axis=0)), csv["rmse"], rtol=1e-10)
    variant = common.path_variant(cfg, "train")
    assert variant.startswith("_cfg")  # TINY overrides: not the default training's figure
    assert (tmp / f"results/figures/gp_heldout_{method}{variant}_planar2_train_on_planar2_test.png").exists()


def test_heldout_figure_is_keyed_by_variant(tmp_path):
    """Two variants of one training (paths.variant) must not overwrite each other's Fig. 6.13."""
    from gpmpc.stages.figures import gp_heldout

    t, y = np.arange(5) * 0.1, np.zeros((5, 2))
    a = gp_heldout("tr", "te", "vfe", t, y, y, y + 1.0, tmp_path)
    b = gp_heldout("tr", "te", "vfe", t, y, y, y + 1.0, tmp_path, variant="_s1")
    assert a.name == "gp_heldout_vfe_tr_on_te.png" and b.name == "gp_heldout_vfe_s1_tr_on_te.png"
    assert a.exists() and b.exists()


def test_eval_on_missing_experiment_fails_clearly_before_training(collected, monkeypatch):
    def no_training(*args, **kwargs):
        raise AssertionError("trained before the held-out log was checked")

    monkeypatch.setattr(train, "fit_with_history", no_training)
    base = ["experiment=planar2_train", "gp=vfe", *TINY, *TINY_GP]
    with pytest.raises(MissingInputError, match="gpmpc collect experiment=ur10e_lab_joint"):  # known, not collected
        train.run(compose_cfg([*base, "eval_on=ur10e_lab_joint"], collected))
    for name in ("planar2_nowhere", "../../tmp"):  # not an experiment: never a path
        with pytest.raises(ConfigError) as err:
            train.run(compose_cfg([*base, f"eval_on={name}"], collected))
        assert err.value.field == "eval_on"


def test_default_train_has_no_heldout_evaluation(collected):
    cfg = compose_cfg(["experiment=planar2_train", "gp=vfe", *TINY, *TINY_GP, "gp.num_inducing=4"], collected)
    assert cfg.eval_on is None
    res = train.run(cfg)
    assert "heldout" not in res and "heldout" not in load_gp(res["path"]).metadata


def test_bench_gp_writes_records_with_the_issue_keys(collected):
    from gpmpc.stages import bench

    cfg = compose_cfg(
        [
            "experiment=planar2_train",
            "bench=gp",
            *TINY,
            "bench.datasets=[planar2_train,ur10e_synthetic]",
            "bench.synthetic.n=60",
            "bench.compare=[vfe,svgp]",
            "bench.num_inducing=4",
            "bench.folds=2",
            "bench.baseline_iterations=5",
            "bench.methods.vfe.iterations=5",
            "bench.methods.svgp.iterations=5",
        ],
        collected,
    )
    recs = bench.run(cfg)["records"]
    import json

    assert json.loads((collected / "results/bench/gp_training.json").read_text()) == recs
    keys = {
        "dataset",
        "method",
        "optimizer",
        "n_train",
        "n_inputs",
        "n_outputs",
        "num_inducing",
        "train_s",
        "cv_rmse",
        "baseline_train_s",
        "baseline_cv_rmse",
    }
    assert [(r["dataset"], r["method"]) for r in recs] == [
        ("planar2_train", "vfe"),
        ("planar2_train", "svgp"),
        ("ur10e_synthetic", "vfe"),
        ("ur10e_synthetic", "svgp"),
    ]
    for r in recs:
        assert keys <= set(r) and r["num_inducing"] == 4 and r["baseline_iterations"] == 5
        assert len(r["cv_rmse"]) == r["n_outputs"] == len(r["baseline_cv_rmse"])
        assert r["train_s"] > 0 and r["baseline_train_s"] > 0
    assert (recs[2]["n_train"], recs[2]["n_inputs"], recs[2]["n_outputs"]) == (60, 18, 6)
    assert recs[0]["optimizer"] == "lbfgs" and recs[0]["n_train"] == 40


@pytest.mark.parametrize(
    "overrides, field",
    [
        (["cv.sweep_num_inducing=[5,0]"], "cv.sweep_num_inducing"),
        (["cv.sweep_num_inducing=[5,100000]"], "cv.sweep_num_inducing"),
        (["cv.studies=[inducing]", "cv.sweep_method=fitcc"], "cv.sweep_method"),
        (["cv.compare=[vfe,svgpp]"], "cv.compare"),
        # a repeated entry ran (and tabulated) the same CV twice; [vfe,vfe] then crashed the figure (exit 1)
        (["cv.compare=[vfe,vfe]"], "cv.compare"),
        (["cv.sweep_num_inducing=[5,5]"], "cv.sweep_num_inducing"),
        (["cv.studies=[methods,methods]"], "cv.studies"),
        # more inducing points than samples: once reported as the train stage's 'gp.num_inducing'
        (["cv.methods.vfe.num_inducing=5000"], "cv.methods.vfe.num_inducing"),
        (["cv.studies=[inducing]", "+cv.methods.exact={method:exact}", "cv.sweep_method=exact"], "cv.sweep_method"),
    ],
)
def test_bad_study_settings_fail_before_any_fit(collected, monkeypatch, overrides, field):
    def no_fit(*args, **kwargs):
        raise AssertionError("a fold was fitted before the study settings were checked")

    monkeypatch.setattr(cv, "cross_validate", no_fit)
    with pytest.raises(ConfigError) as err:
        cv.run(compose_cfg(["experiment=planar2_train", *TINY, *overrides], collected))
    assert err.value.field == field
    if "unknown method" in err.value.problem:  # the fix lists the known methods
        assert "choose from ['fitc', 'vfe', 'svgp']" in err.value.fix
    else:
        assert field in err.value.fix
    if "more than once" in err.value.problem:
        assert "list each entry once" in err.value.fix


def test_a_gp_error_names_the_cv_field_the_user_set(collected):
    """The shared gp code names its fields as `gpmpc train` does (gp.<key>): cv re-labels them."""
    cfg = compose_cfg(
        ["experiment=planar2_train", *TINY, *TINY_CV, "cv.studies=[methods]", "cv.compare=[vfe]"]
        + ["cv.methods.vfe.jitter=-1"],
        collected,
    )
    with pytest.raises(ConfigError) as err:
        cv.run(cfg)
    assert err.value.field == "cv.methods.vfe.jitter" and "cv.methods.vfe.jitter" in err.value.fix
    assert isinstance(err.value.__cause__, ConfigError) and err.value.__cause__.field == "gp.jitter"
    # in the M~ sweep, the M~ comes from cv.sweep_num_inducing; other fields pass through untouched
    with pytest.raises(ConfigError) as err, cv._gp_fields_as("cv.methods.vfe", "cv.sweep_num_inducing"):
        raise ConfigError("gp.num_inducing", "must be an integer in [1, N=3], got 6", "use fewer")
    assert err.value.field == "cv.sweep_num_inducing" and err.value.fix == "use fewer (set cv.sweep_num_inducing)"
    with pytest.raises(ConfigError) as err, cv._gp_fields_as("cv.methods.vfe"):
        raise ConfigError("dataset", "the dataset is empty", "collect training data first")
    assert err.value.field == "dataset"


def _fake_cross_validate(data, g, k, seed):
    P = len(data.output_names)
    return [{"fold": i, "n_train": 30, "n_test": 10, "rmse": np.full(P, 0.1 + i), "train_s": 0.01} for i in range(k)]


def test_cv_outputs_are_replaced_together(collected, tmp_path, monkeypatch, capsys):
    """A study's tables and figure are one group (cv.run); under `gpmpc cv` (grouped) both studies' are."""
    import shutil

    from gpmpc.stages import figures
    from pipeline import cv as cv_entry
    from pipeline._entry import run_stage

    shutil.copytree(collected / "data", tmp_path / "data")
    monkeypatch.setattr(cv, "cross_validate", _fake_cross_validate)
    cfg = compose_cfg(["experiment=planar2_train", *TINY, *TINY_CV], tmp_path)
    results = tmp_path / "results"
    (results / "planar2_train").mkdir(parents=True)
    earlier = results / "planar2_train/cv_methods.csv"
    earlier.write_text("earlier")

    def broken_figure(*args, **kwargs):
        raise ConfigError("figures", "cannot draw", "fix the figure")

    monkeypatch.setattr(figures, "cv_inducing", broken_figure)
    with pytest.raises(SystemExit) as done:  # the inducing figure fails after the methods study was written
        run_stage("cv", cv.run, cfg, grouped=True)
    assert done.value.code == 2 and "cannot draw" in capsys.readouterr().err
    assert earlier.read_text() == "earlier"
    assert sorted(p.name for p in results.rglob("*") if p.is_file()) == ["cv_methods.csv"]  # no new file, no temp

    monkeypatch.setattr(figures, "cv_methods", broken_figure)  # cv.run alone: a study's CSVs wait for its figure
    with pytest.raises(ConfigError, match="cannot draw"):
        cv.run(cfg)
    assert earlier.read_text() == "earlier"
    assert sorted(p.name for p in results.rglob("*") if p.is_file()) == ["cv_methods.csv"]

    seen = {}
    monkeypatch.setattr(cv_entry, "run_stage", lambda stage, target, cfg, **kw: seen.update(stage=stage, **kw))
    cv_entry.main.__wrapped__(cfg)
    assert seen == {"stage": "cv", "grouped": True}
