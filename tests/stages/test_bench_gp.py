"""`gpmpc bench gp` with tiny settings: record keys, the Adam baseline, and baseline parts split over invocations."""

from __future__ import annotations

import json

import numpy as np
import pytest

from gpmpc.errors import ConfigError, LogError
from gpmpc.stages import bench, bench_gp
from tests.conftest import compose_cfg

TINY = [
    "bench=gp",
    "bench.datasets=[ur10e_synthetic]",
    "bench.compare=[vfe,svgp]",
    "bench.synthetic.n=48",
    "bench.folds=2",
    "bench.num_inducing=4",
    "bench.baseline_iterations=12",
    "bench.baseline_log_every=6",
    "bench.methods.vfe.iterations=15",
    "bench.methods.svgp.iterations=15",
    "bench.methods.vfe.num_threads=1",
    "bench.cv_seeds=1",
    "bench.reference.vfe.iterations=20",
]
KEYS = (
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
)


def _records(tmp):
    return json.loads((tmp / "results" / "bench" / "gp_training.json").read_text())


def test_bench_gp_writes_records_with_baseline(tmp_path):
    bench.run(compose_cfg(TINY, tmp_path))
    recs = _records(tmp_path)
    assert [(r["dataset"], r["method"]) for r in recs] == [("ur10e_synthetic", "vfe"), ("ur10e_synthetic", "svgp")]
    for r in recs:
        assert all(k in r for k in KEYS)
        assert (r["n_train"], r["n_inputs"], r["n_outputs"], r["num_inducing"]) == (48, 18, 6, 4)
        assert len(r["cv_rmse"]) == 6 and len(r["baseline_cv_rmse"]) == 6
        assert np.all(np.isfinite(r["cv_rmse"])) and r["train_s"] > 0 and r["baseline_train_s"] > 0
        assert r["baseline_iterations"] == 12 and r["baseline_parts_done"] == ["full", "0/0", "0/1"]
        assert r["seeds"] == [0] and np.shape(r["cv_rmse_folds"]) == (1, 2, 6)
    assert recs[0]["optimizer"] == "lbfgs" and recs[0]["stop_reason"] in ("tolerance", "grad_tolerance", "iterations")
    for r in recs:  # the per-fold figures behind the means, and the per-output verdict derived from them
        np.testing.assert_allclose(np.mean(r["cv_rmse_folds"], axis=(0, 1)), r["cv_rmse"], rtol=1e-12)
        np.testing.assert_allclose(np.mean(r["baseline_cv_rmse_folds"], axis=(0, 1)), r["baseline_cv_rmse"], rtol=1e-12)
        ratio = np.asarray(r["cv_rmse"]) / np.asarray(r["baseline_cv_rmse"])
        np.testing.assert_allclose(r["cv_rmse_ratio"], ratio)
        assert r["cv_no_worse"] == (ratio <= 1).tolist()
        np.testing.assert_allclose(r["cv_diff_mean"], np.asarray(r["cv_rmse"]) - r["baseline_cv_rmse"], atol=1e-12)
        assert np.all(np.asarray(r["cv_diff_sem"]) >= 0)
    assert len(recs[0]["objective"]) == 6 and len(recs[0]["baseline_objective"]) == 6  # full-batch: the bound
    assert recs[1]["objective"] is None  # svgp: no deterministic final objective
    for r in recs:  # the numerics of each sparse fit: jitter, effective rank, export accuracy
        assert len(r["jitter_used"]) == 6 and all(j >= 1e-6 for j in r["jitter_used"])
        assert all(1 <= k <= 4 for k in r["effective_rank"]) and r["export_instructions"] > 0
        assert r["export_var_rel_err_max"] < 1e-8 and r["export_mean_abs_err_max"] < 1e-9
    vfe, svgp = recs
    assert len(vfe["objective_jitter_free"]) == 6 and len(vfe["reference_objective_jitter_free"]) == 6
    want = (np.asarray(vfe["objective_jitter_free"]) >= vfe["reference_objective_jitter_free"]).tolist()
    assert vfe["bound_at_least_reference"] == want and vfe["reference_train_s"] > 0
    assert svgp["objective_jitter_free"] is None and svgp.get("reference_objective_jitter_free") is None
    assert (tmp_path / "results" / "bench" / "gp_training.csv").exists()


def test_baseline_parts_split_over_invocations_merge_to_the_same_result(tmp_path):
    one = tmp_path / "one"
    bench.run(compose_cfg([*TINY, "bench.compare=[vfe]"], one))
    whole = _records(one)[0]
    two = tmp_path / "two"
    bench.run(compose_cfg([*TINY, "bench.compare=[vfe]", "bench.baseline_parts=[full,1]"], two))
    first = _records(two)[0]
    assert first["baseline_cv_rmse"] is None and first["baseline_train_s"] is not None  # fold 0 still missing
    assert first["baseline_parts_done"] == ["full", "0/1"]
    cache = two / "results" / "bench" / "gp_baseline_cache"
    assert len(list(cache.glob("ur10e_synthetic_vfe_*.json"))) == 2
    bench.run(compose_cfg([*TINY, "bench.compare=[vfe]", "bench.baseline_parts=[0]", "bench.baseline_only=true"], two))
    merged = _records(two)[0]
    np.testing.assert_allclose(merged["baseline_cv_rmse"], whole["baseline_cv_rmse"], rtol=1e-9)
    assert merged["train_s"] == first["train_s"]  # main figures kept from the first invocation
    np.testing.assert_allclose(merged["cv_rmse"], whole["cv_rmse"], rtol=1e-9)


def test_cv_over_several_seeds_averages_paired_fits(tmp_path):
    """cv_seeds=2: both sides cross-validate with seeds 0 and 1 (different k-means starts, so different figures);
    the means are over seeds and folds, and the paired difference is taken per fold after averaging over seeds."""
    bench.run(compose_cfg([*TINY, "bench.compare=[vfe]", "bench.cv_seeds=2"], tmp_path))
    r = _records(tmp_path)[0]
    assert r["seeds"] == [0, 1] and r["baseline_parts_done"] == ["full", "0/0", "0/1", "1/0", "1/1"]
    ours, base = np.asarray(r["cv_rmse_folds"]), np.asarray(r["baseline_cv_rmse_folds"])
    assert ours.shape == base.shape == (2, 2, 6)
    assert not np.allclose(ours[0], ours[1]) and not np.allclose(base[0], base[1])
    np.testing.assert_allclose(r["cv_rmse_seeds"], ours.mean(1), rtol=1e-12)
    np.testing.assert_allclose(r["baseline_cv_rmse_seeds"], base.mean(1), rtol=1e-12)
    d = (ours - base).mean(0)
    np.testing.assert_allclose(r["cv_diff_sem"], d.std(0, ddof=1) / np.sqrt(2), rtol=1e-12)
    assert r["cv_no_worse_within_noise"] == (d.mean(0) <= 2.0 * d.std(0, ddof=1) / np.sqrt(2)).tolist()
    single = tmp_path / "single"  # seed 0 alone reproduces the first seed's folds of the two-seed run
    bench.run(compose_cfg([*TINY, "bench.compare=[vfe]"], single))
    np.testing.assert_allclose(_records(single)[0]["cv_rmse_folds"][0], ours[0], rtol=1e-9)


def test_verdict_strict_and_within_noise():
    """Two folds, one seed, two outputs. Output 1: ours worse by 0.1 on both folds (no spread: outside the noise);
    output 2: worse by 0.3 on one fold, better by 0.1 on the other (mean +0.1, standard error 0.2: within it)."""
    rec = {
        "cv_rmse": [1.1, 1.1],
        "baseline_cv_rmse": [1.0, 1.0],
        "cv_rmse_folds": [[[1.1, 1.3], [1.1, 0.9]]],
        "baseline_cv_rmse_folds": [[[1.0, 1.0], [1.0, 1.0]]],
    }
    v = bench_gp._verdict(rec, noise_sems=2.0)
    assert v["cv_no_worse"] == [False, False]
    np.testing.assert_allclose(v["cv_diff_mean"], [0.1, 0.1])
    np.testing.assert_allclose(v["cv_diff_sem"], [0.0, 0.2], atol=1e-12)
    assert v["cv_no_worse_within_noise"] == [False, True]
    assert bench_gp._verdict({**rec, "baseline_cv_rmse": None}, 2.0)["cv_no_worse"] is None
    assert v["baseline_seed_ratio_max"] is None  # one seed: no spread to measure


def test_verdict_reports_the_baselines_spread_over_seeds():
    """Three seeds, two folds, one output: baseline 1.0 / 1.2 / 0.8; seed 1 against the others' mean 0.9 is the
    worst."""
    rec = {
        "cv_rmse": [1.0],
        "baseline_cv_rmse": [1.0],
        "cv_rmse_folds": [[[1.0], [1.0]]] * 3,
        "baseline_cv_rmse_folds": [[[1.0], [1.0]], [[1.1], [1.3]], [[0.8], [0.8]]],
    }
    np.testing.assert_allclose(bench_gp._verdict(rec, 2.0)["baseline_seed_ratio_max"], [1.2 / 0.9])


def test_cv_seeds_below_one_is_a_config_error(tmp_path):
    with pytest.raises(ConfigError, match="cv_seeds"):
        bench.run(compose_cfg([*TINY, "bench.compare=[vfe]", "bench.cv_seeds=0"], tmp_path))


@pytest.mark.parametrize(
    ("override", "field"),
    [
        ("bench.compare=[vfee]", "bench.compare"),
        ("bench.datasets=[]", "bench.datasets"),
        ("bench.folds=1", "bench.folds"),
        ("bench.num_inducing=0", "bench.num_inducing"),
        ("bench.baseline_iterations=-5", "bench.baseline_iterations"),
        ("bench.max_samples=-3", "bench.max_samples"),
        ("bench.max_samples=1", "bench.max_samples"),  # fewer samples than the 2 folds
        ("bench.noise_sems=-1", "bench.noise_sems"),
        ("bench.baseline_learning_rate=0", "bench.baseline_learning_rate"),
        ("bench.compare=[]", "bench.compare"),
        ("bench.compare=[vfe,svgp,vfe]", "bench.compare"),
        ("bench.datasets=[ur10e_synthetic,ur10e_synthetic]", "bench.datasets"),
        ("bench.folds=100000", "bench.folds"),  # more than bench.max_samples keeps
        ("bench.num_inducing=100000", "bench.num_inducing"),  # more than the 48 samples
        ("bench.num_inducing=25", "bench.num_inducing"),  # more than a 2-fold CV fit's 24 training samples
    ],
)
def test_bad_settings_name_their_field_before_any_fit(tmp_path, override, field):
    with pytest.raises(ConfigError) as err:
        bench.run(compose_cfg([*TINY, override], tmp_path))
    assert err.value.field == field
    assert not (tmp_path / "results/bench").exists()


def test_unknown_baseline_part_is_a_config_error(tmp_path):
    with pytest.raises(ConfigError, match="baseline_parts"):
        bench.run(compose_cfg([*TINY, "bench.compare=[vfe]", "bench.baseline_parts=[7]"], tmp_path))


def test_baseline_cache_key_ignores_neutral_new_knobs_only(tmp_path):
    """A knob at the value that reproduces the old behaviour (restarts: 1) keeps cached baseline fits valid; any
    setting that changes the fit (restarts: 2, another learning rate) gives a new key."""
    from omegaconf import OmegaConf

    from gpmpc.gp import GPDataset
    from gpmpc.stages.bench_gp import _FitCache

    cache = _FitCache(str(tmp_path))
    data = GPDataset(np.zeros((5, 2)), np.ones((5, 1)))
    g = OmegaConf.create({"method": "vfe", "optimizer": "adam", "learning_rate": 0.01})

    def key(**extra):
        return cache.path(data, "d", "vfe", OmegaConf.merge(g, extra), 0, "full")

    assert key() == key(restarts=1) == key(tolerance=1e-3)  # neutral value / L-BFGS-only knob under Adam
    assert key() == key(lengthscale_prior_std=None, lengthscale_prior_median=3.0)  # no prior: maximum likelihood
    assert len({key(), key(restarts=2), key(learning_rate=0.02), key(lengthscale_prior_std=2.0)}) == 4


def test_baseline_is_maximum_likelihood_while_vfe_uses_the_lengthscale_prior():
    """The Adam baseline is the thesis' training (no hyperprior, conf/bench/gp.yaml baseline_overrides); the method
    under test keeps conf/gp/vfe.yaml's prior."""
    b = compose_cfg(["bench=gp"]).bench
    assert b.methods.vfe.lengthscale_prior_std > 0
    for method in ("vfe", "fitc"):
        assert bench_gp._baseline_config(b, method, b.methods[method]).lengthscale_prior_std is None


def test_folds_beyond_the_data_name_the_bench_field(tmp_path):
    with pytest.raises(ConfigError, match="has 48 samples") as err:
        bench.run(compose_cfg([*TINY, "bench.max_samples=null", "bench.folds=100"], tmp_path))
    assert err.value.field == "bench.folds"


def test_a_bad_baseline_cache_entry_is_refitted_and_replaced(tmp_path, capsys):
    run = [*TINY, "bench.compare=[vfe]"]
    bench.run(compose_cfg(run, tmp_path))
    good = _records(tmp_path)[0]
    cache = sorted((tmp_path / "results" / "bench" / "gp_baseline_cache").glob("*.json"))
    full = next(p for p in cache if "_full_" in p.name)
    folds = [p for p in cache if p != full]
    damage = {full: '{"train_s": "abc"}', folds[0]: '{"train_s": 1.0, "rm', folds[1]: "[1, 2]"}
    for path, text in damage.items():
        path.write_text(text)
    capsys.readouterr()
    bench.run(compose_cfg([*run, "bench.baseline_only=true"], tmp_path))
    err = capsys.readouterr().err
    for path in damage:
        assert f"ignoring baseline cache entry {path}" in err
    again = _records(tmp_path)[0]
    assert isinstance(again["baseline_train_s"], float) and again["baseline_parts_done"] == good["baseline_parts_done"]
    np.testing.assert_allclose(again["baseline_cv_rmse"], good["baseline_cv_rmse"], rtol=1e-9)
    for path in damage:  # replaced by the re-fit
        assert isinstance(json.loads(path.read_text())["train_s"], float)
    assert sorted(p.name for p in cache[0].parent.iterdir()) == sorted(p.name for p in cache)  # no temporaries


def test_cache_entries_of_the_wrong_shape_are_absent(tmp_path):
    from gpmpc.stages.bench_gp import _FitCache

    cache, path = _FitCache(str(tmp_path)), tmp_path / "e.json"
    cases = {
        '{"train_s": 2.0, "rmse": [0.1, 0.2]}': True,
        '{"train_s": 2.0, "rmse": [0.1]}': False,  # another number of outputs
        '{"train_s": 2.0, "rmse": ["a", 0.2]}': False,
        '{"train_s": -1, "rmse": [0.1, 0.2]}': False,
        '{"train_s": true, "rmse": [0.1, 0.2]}': False,
        '{"train_s": NaN, "rmse": [0.1, 0.2]}': False,
        "": False,
    }
    for text, ok in cases.items():
        path.write_text(text)
        assert (cache.get(path, "0", 2) is not None) == ok, text
    path.write_bytes(b"\xff\xfe")
    assert cache.get(path, "0", 2) is None
    path.write_text('{"train_s": 2.0, "objective": null}')  # svgp: no objective
    assert cache.get(path, "full", 2) == {"train_s": 2.0, "objective": None}
    assert cache.get(tmp_path / "missing.json", "full", 2) is None


@pytest.mark.parametrize("text", ['[{"dataset": ', "[1, 2]"])
def test_a_damaged_merge_target_fails_before_any_fit(tmp_path, text):
    out = tmp_path / "results" / "bench" / "gp_training.json"
    out.parent.mkdir(parents=True)
    out.write_text(text)
    with pytest.raises(LogError, match="gp_training.json"):
        bench.run(compose_cfg(TINY, tmp_path))
    assert out.read_text() == text and sorted(p.name for p in out.parent.iterdir()) == ["gp_training.json"]
