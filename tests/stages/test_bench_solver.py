"""`gpmpc bench solver`: the per-step breakdown of the RTI phases (QP solver vs Python overhead) in its records."""

from __future__ import annotations

import json

import numpy as np
import pytest

from gpmpc.errors import ConfigError, LogError, SolverError
from gpmpc.stages import bench
from tests.conftest import compose_cfg

BASE = [
    "experiment=planar2_train",
    "experiment.duration=0.2",
    "progress_every=0",
    "bench.skip=[gp_mpc,nmpc,gp_mpc_hpipm,nmpc_hpipm]",
]
ON_PLANAR2 = [
    "bench.systems.linear_mpc_eq_off=[planar2]",
    "bench.systems.linear_mpc_eq_off_hpipm=[planar2]",
    "bench.systems.linear_mpc_eq_off_qps=[planar2]",
]
TINY = [*BASE, *ON_PLANAR2, "controller.mpc.codegen.enabled=false"]
BREAKDOWN = (
    "t_qp_median_ms",
    "t_qp_core_median_ms",
    "t_qp_data_median_ms",
    "t_python_overhead_median_ms",
    "t_prep_qp_median_ms",
    "t_prep_python_overhead_median_ms",
    "qp_iterations_median",
    "qp_calls_mean",
    "share_steps_presolved",
    "share_steps_bounds_active",
)


def test_records_carry_a_consistent_breakdown(tmp_path):
    scale = [f"bench.reference_scale.linear_mpc_eq_off{s}=3.0" for s in ("", "_hpipm", "_qps")]
    bench.run(compose_cfg([*TINY, *scale], tmp_path))
    recs = {r["controller"]: r for r in json.loads((tmp_path / "results/bench/solver.json").read_text())}
    assert set(recs) == {"linear_mpc", "linear_mpc_eq_off", "linear_mpc_eq_off_hpipm", "linear_mpc_eq_off_qps"}
    off, base = recs["linear_mpc_eq_off"], recs["linear_mpc_eq_off_hpipm"]
    assert (off["qp_solver"], base["qp_solver"], off["baseline"]) == ("riccati", "hpipm", "linear_mpc_eq_off_hpipm")
    assert off["ratio_to_baseline"] == off["t_total_median_ms"] / base["t_total_median_ms"]
    assert "baseline" not in base
    for r in recs.values():
        for key in BREAKDOWN:
            assert key in r and r[key] >= 0.0, key
        assert r["t_qp_core_median_ms"] <= r["t_qp_median_ms"] <= r["t_feedback_median_ms"]
        assert r["t_python_overhead_median_ms"] <= r["t_feedback_median_ms"]
        assert r["t_prep_qp_median_ms"] <= r["t_prep_median_ms"]
        assert r["qp_iterations_median"] == r["qp_iter_median"]
        for key in ("cpu_other_share", "cpu_steal_share"):  # how quiet the machine was (None off Linux)
            assert r[key] is None or 0.0 <= r[key] <= 1.0, key
        assert r["loadavg_before"] is None or len(r["loadavg_after"]) == 3
        assert r["noise_probe_median_us"] > 0.0 and r["noise_probe_p99_ratio"] >= 1.0  # timed once per step
        assert r["noise_probe_slowdown"] >= 1.0  # relative to the invocation's quietest record
    assert min(r["noise_probe_slowdown"] for r in recs.values()) == 1.0
    assert off["reference_scale"] == 3.0 and off["share_steps_presolved"] == 0.0 and off["qp_calls_mean"] >= 1.0
    assert off["share_steps_bounds_active"] > 0.0  # the scaled reference drives the plan onto its bounds
    assert off["t_qp_median_ms"] > 0.0 and off["qp_iterations_median"] > 0
    assert off["qp_iterations_p99"] >= off["qp_iterations_median"]
    # the planar arm's feedback-linearised joints: one riccati recursion each; HPIPM has no blocks
    assert (off["qp_blocks"], base["qp_blocks"]) == (2, 1)
    assert recs["linear_mpc_eq_off_qps"]["baseline"] == "linear_mpc_eq_off"  # one QP per joint against the default


def test_a_controller_limited_to_other_systems_is_not_run(tmp_path):
    out = bench.run(
        compose_cfg([*BASE, "controller.mpc.codegen.enabled=false", "bench.noise_probe_iterations=0"], tmp_path)
    )
    assert [r["controller"] for r in out["records"]] == ["linear_mpc"]
    assert out["records"][0]["noise_probe_p99_ratio"] is None  # the probe switched off


@pytest.mark.parametrize(
    ("override", "field"),
    [
        ("bench.repeats=0", "bench.repeats"),
        ("bench.repeats=-2", "bench.repeats"),
        ("bench.sqp_max_iter=0", "bench.sqp_max_iter"),
        ("bench.sqp_tol=0.0", "bench.sqp_tol"),
        ("bench.noise_probe_iterations=-1", "bench.noise_probe_iterations"),
        ("bench.slowdown_warn=0", "bench.slowdown_warn"),
        ("bench.skip=[nmcp]", "bench.skip"),
        ("+bench.systems.nmcp=[planar2]", "bench.systems"),
        ("+bench.reference_scale.linear=2.0", "bench.reference_scale"),
        ("bench.baselines.nmpc=nmpc_hpimp", "bench.baselines"),
        ("bench.system=ur10e", "bench.system"),  # planar2 timings under ur10e's merge key
        (
            "bench.skip=[linear_mpc,gp_mpc,nmpc,linear_mpc_eq_off,gp_mpc_hpipm,nmpc_hpipm,linear_mpc_eq_off_hpipm]",
            "bench.skip",
        ),
    ],
)
def test_bad_settings_name_their_field_before_anything_runs(tmp_path, override, field):
    with pytest.raises(ConfigError) as err:
        bench.run(compose_cfg(["experiment=planar2_train", override], tmp_path))
    assert err.value.field == field
    assert not (tmp_path / "results/bench").exists()


def test_sqp_reference_rejects_a_zero_iteration_budget():
    from gpmpc.ocp.reference_solvers import solve_sqp

    with pytest.raises(SolverError, match="max_iter"):
        solve_sqp(None, np.zeros(2), np.zeros((2, 2)), max_iter=0)
    with pytest.raises(SolverError, match="tol"):
        solve_sqp(None, np.zeros(2), np.zeros((2, 2)), max_iter=3, tol=float("nan"))


def test_the_system_label_must_be_the_experiments_robot(tmp_path):
    with pytest.raises(ConfigError, match="robot 'planar2'") as err:
        bench.run(compose_cfg(["experiment=planar2_train", "bench.system=space3"], tmp_path))
    assert err.value.field == "bench.system" and "bench.system=planar2" in err.value.fix
    # the default label is the experiment's robot
    assert compose_cfg(["experiment=ur10e_joint", "bench=solver"]).bench.system == "ur10e"


@pytest.mark.parametrize("text", ['[{"system": ', "[1, 2]", '{"a": 1}'])
def test_a_damaged_merge_target_fails_before_anything_runs(tmp_path, text, monkeypatch):
    out = tmp_path / "results" / "bench" / "solver.json"
    out.parent.mkdir(parents=True)
    out.write_text(text)
    monkeypatch.setattr(bench, "build_controller", lambda *a: pytest.fail("ran a controller"))
    with pytest.raises(LogError, match="solver.json"):
        bench.run(compose_cfg(BASE, tmp_path))
    assert out.read_text() == text


def test_records_replace_by_key_and_json_and_csv_are_written_together(tmp_path, monkeypatch):
    out = str(tmp_path / "b" / "solver")
    key = ("system", "controller")
    bench.write_records(out, [{"system": "ur10e", "controller": "a", "t": 1}, {"system": "p", "controller": "a"}], key)
    merged = bench.write_records(out, [{"system": "ur10e", "controller": "a", "t": 2}], key)
    assert merged == [{"system": "p", "controller": "a"}, {"system": "ur10e", "controller": "a", "t": 2}]
    before = {s: (tmp_path / "b" / f"solver.{s}").read_text() for s in ("json", "csv")}

    def csv_fails(self, *a, **k):
        raise OSError("disk full")

    monkeypatch.setattr(bench.pd.DataFrame, "to_csv", csv_fails)
    with pytest.raises(OSError, match="disk full"):
        bench.write_records(out, [{"system": "ur10e", "controller": "a", "t": 3}], key)
    assert {s: (tmp_path / "b" / f"solver.{s}").read_text() for s in ("json", "csv")} == before
    assert sorted(p.name for p in (tmp_path / "b").iterdir()) == ["solver.csv", "solver.json"]  # no temporaries
