"""Logs that are valid MCAP but hold the wrong contents: vectors of the wrong length, /solver/stats without a field
the metrics read, a run config (or config_diff) that is JSON but no object, a GP training log without its
objective. `gpmpc tabulate` and `gpmpc train` refuse them with a LogError naming the file and the field (exit 2
through the CLI); `gpmpc aggregate` and `gpmpc study` list such a run as unreadable and go on."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

from gpmpc import closed_loop as ch
from gpmpc.errors import LogError
from gpmpc.logs.reader import read_log
from gpmpc.logs.writer import LogWriter
from gpmpc.stages import aggregate, common, study, tabulate, train
from gpmpc.stages.figures_training import check_training_log
from gpmpc.stages.train import T_TRAINING, flat_record
from tests.conftest import compose_cfg, tabulate_only

T = 40  # steps of a hand-made run
PLANAR = ["experiment=planar2_train", "controller=linear_mpc"]
SOLVER_ROW = {
    "t_prep_ms": 0.2,
    "t_feedback_ms": 0.5,
    "t_total_ms": 0.7,
    "qp_iter": 2,
    "status": "solved",
    "failed": False,
}


def _write(path, cfg, *, stage="evaluate", widths=None, drop_solver=(), solver=None, run=None, gp=False):
    """A planar2 (2-joint) closed-loop log of T steps with the channels the metrics read. ``widths``: {(topic,
    field): length} of vectors logged with another length; ``drop_solver``: /solver/stats fields left out;
    ``solver``: fields written with other values; ``run``: keys of the run metadata replaced (JSON values); ``gp``:
    write GP-MPC's /gp/prediction."""
    widths = widths or {}
    metadata = common.run_metadata(cfg, stage)
    metadata["run"].update(run or {})
    t = np.arange(T + 1) * float(cfg.sim.control_period)
    q = np.stack([np.sin(t), np.cos(t)], axis=1)

    def vec(topic, field, row):
        n = widths.get((topic, field), len(row))
        return np.resize(np.asarray(row, float), n)

    with LogWriter(path, metadata=metadata) as w:
        for k in range(T + 1):
            w.write(ch.T_MEASURED, t[k], {"k": k, "q": vec(ch.T_MEASURED, "q", q[k] + 0.01),
                                          "qd": vec(ch.T_MEASURED, "qd", np.zeros(2))})  # fmt: skip
            w.write(ch.T_REFERENCE, t[k], {"q": vec(ch.T_REFERENCE, "q", q[k]),
                                           "qd": vec(ch.T_REFERENCE, "qd", np.zeros(2))})  # fmt: skip
            if k < T:
                w.write(ch.T_U, t[k], {"u": np.zeros(2)})
                w.write(ch.T_TAU, t[k], {"tau": [(-1.0) ** k, 0.0]})
                w.write(ch.T_PRED, t[k], {"x": vec(ch.T_PRED, "x", np.r_[q[k + 1] + 0.01, 0.0, 0.0])})
                if gp:
                    w.write(ch.T_GP, t[k], {"mean": vec(ch.T_GP, "mean", np.zeros(2)), "var": np.full(2, 0.01)})
                row = {**SOLVER_ROW, **(solver or {})}
                w.write(ch.T_SOLVER, t[k], {f: v for f, v in row.items() if f not in drop_solver})
    return path


def _planar_log(tmp, **damage):
    cfg = compose_cfg(PLANAR, tmp)
    return _write(common.evaluation_log_path(cfg), cfg, **damage)


def _tabulate(tmp):
    overrides = [*tabulate_only("planar2_train"), "tabulate.experiments={planar2_train:[linear_mpc]}"]
    return tabulate.run(compose_cfg(overrides, tmp))


def _refused(tmp, *words):
    """tabulate's LogError on the planar2_train linear MPC log, which names that log and ``words``."""
    with pytest.raises(LogError) as err:
        _tabulate(tmp)
    text = str(err.value)
    assert str(common.evaluation_log_path(compose_cfg(PLANAR, tmp))) in text
    assert all(w in text for w in words), text
    assert "fix: " in text
    return text


WIDTHS = [
    ({(ch.T_MEASURED, "q"): 3}, ["'/state/measured.q' has length 3", "2 joints"]),
    ({(ch.T_MEASURED, "q"): 3, (ch.T_MEASURED, "qd"): 3, (ch.T_PRED, "x"): 6}, ["/state/measured.q", "2 joints"]),
    ({(ch.T_MEASURED, "qd"): 3}, ["'/state/measured.qd' has length 3, expected 2"]),
    ({(ch.T_REFERENCE, "q"): 3}, ["'/reference.q' has length 3, expected 2"]),
    ({(ch.T_REFERENCE, "qd"): 1}, ["'/reference.qd' has length 1, expected 2"]),
    ({(ch.T_PRED, "x"): 3}, ["'/prediction/one_step.x' has length 3, expected 4"]),
    ({(ch.T_PRED, "x"): 6}, ["'/prediction/one_step.x' has length 6, expected 4"]),
]


@pytest.mark.parametrize("widths, words", WIDTHS)
def test_tabulate_refuses_vectors_of_the_wrong_length(tmp_path, widths, words):
    _planar_log(tmp_path, widths=widths)
    _refused(tmp_path, *words)


@pytest.mark.parametrize("field", ["failed", "t_total_ms", "t_prep_ms", "t_feedback_ms"])
def test_tabulate_refuses_solver_stats_without_a_field_the_metrics_read(tmp_path, field):
    _planar_log(tmp_path, drop_solver=(field,))
    _refused(tmp_path, "/solver/stats", f"'{field}'")


def test_tabulate_refuses_solver_stats_fields_of_another_type(tmp_path):
    _planar_log(tmp_path, solver={"failed": "no"})
    _refused(tmp_path, "'/solver/stats.failed'", "boolean")


@pytest.mark.parametrize("value", [[1], None, '"planar2"', 3])  # a str is stored raw: '"planar2"' is a JSON string
def test_tabulate_refuses_a_run_config_that_is_no_object(tmp_path, value):
    _planar_log(tmp_path, run={"config": value})
    _refused(tmp_path, "metadata 'run.config'", "expected an object")


def test_tabulate_refuses_a_run_config_without_a_robot(tmp_path):
    cfg = compose_cfg(PLANAR, tmp_path)
    recorded = common.run_metadata(cfg, "evaluate")["run"]["config"]
    recorded.pop("robot")
    _write(common.evaluation_log_path(cfg), cfg, run={"config": recorded})
    with pytest.raises(LogError) as err:  # a mismatch to the expected config is allowed: the metrics must refuse it
        tabulate.run(compose_cfg([*tabulate_only("planar2_train"), "tabulate.experiments={planar2_train:[linear_mpc]}",
                                  "tabulate.allow_config_mismatch=true"], tmp_path))  # fmt: skip
    assert "run.config" in str(err.value) and str(common.evaluation_log_path(cfg)) in str(err.value)


def test_tabulate_exits_2_through_the_cli_for_a_log_of_the_wrong_contents(tmp_path):
    path = _planar_log(tmp_path, widths={(ch.T_MEASURED, "q"): 3})
    args = ["tabulate", *tabulate_only("planar2_train"), "tabulate.experiments={planar2_train:[linear_mpc]}",
            f"paths.data_dir={tmp_path / 'data'}", f"paths.results_dir={tmp_path / 'results'}"]  # fmt: skip
    proc = subprocess.run([sys.executable, "-m", "gpmpc.cli", *args], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 2, proc.stderr
    assert str(path) in proc.stderr and "/state/measured.q" in proc.stderr and "Traceback" not in proc.stderr


# ---- GP training log ------------------------------------------------------------------------------------------------
def _training_log(tmp, drop=(), P=2, D=6):
    cfg = compose_cfg(["experiment=planar2_train", "controller=gp_mpc"], tmp)
    path = common.gp_training_log_path(cfg)
    with LogWriter(path, metadata=common.run_metadata(cfg, "train")) as w:
        for k in range(4):
            rec = {"iteration": float(k), "objective": -10.0 + k, "rmse": [0.1] * P, "noise_var": [1e-3] * P,
                   "signal_var": [0.5] * P, "lengthscales": [[1.0] * D] * P, "wall_s": 0.1 * k}  # fmt: skip
            w.write(T_TRAINING, 1e-3 * k, {f: v for f, v in flat_record(rec).items() if f not in drop})
    return path


def test_tabulate_refuses_a_training_log_without_its_objective(tmp_path):
    cfg = compose_cfg(["experiment=planar2_train", "controller=gp_mpc"], tmp_path)
    _write(common.evaluation_log_path(cfg), cfg)
    path = _training_log(tmp_path, drop=("objective",))
    with pytest.raises(LogError) as err:
        tabulate.run(compose_cfg([*tabulate_only("planar2_train"), "tabulate.experiments={planar2_train:[gp_mpc]}"],
                                 tmp_path))  # fmt: skip
    assert str(path) in str(err.value) and "'objective'" in str(err.value) and "gpmpc train" in str(err.value)


def test_tabulate_refuses_a_gp_prediction_of_the_wrong_length(tmp_path):
    cfg = compose_cfg(["experiment=planar2_train", "controller=gp_mpc"], tmp_path)
    path = _write(common.evaluation_log_path(cfg), cfg, gp=True, widths={(ch.T_GP, "mean"): 3})
    with pytest.raises(LogError) as err:
        tabulate.run(compose_cfg([*tabulate_only("planar2_train"), "tabulate.experiments={planar2_train:[gp_mpc]}"],
                                 tmp_path))  # fmt: skip
    assert str(path) in str(err.value) and "'/gp/prediction.mean' has length 3, expected 2" in str(err.value)


@pytest.mark.parametrize(
    "drop, words",
    [(("iteration",), "'iteration'"), (("noise_var",), "'noise_var'"), (("lengthscales_out2",), "lengthscales_out2")],
)
def test_the_training_figures_name_the_missing_field(tmp_path, drop, words):
    log = read_log(_training_log(tmp_path, drop=drop), require_topics=(T_TRAINING,))
    with pytest.raises(LogError) as err:
        check_training_log(log)
    assert words in str(err.value) and str(log.path) in str(err.value)
    assert check_training_log(read_log(_training_log(tmp_path / "ok"))) == "planar2_train"


# ---- aggregate and study list such runs ----------------------------------------------------------------------------
DAMAGE = {
    "q of length 3": {"widths": {(ch.T_MEASURED, "q"): 3}},
    "no failed": {"drop_solver": ("failed",)},
    "no t_total_ms": {"drop_solver": ("t_total_ms",)},
    "config [1]": {"run": {"config": [1]}},
    "config null": {"run": {"config": None}},
    "config_diff [1]": {"run": {"config_diff": [1]}},
    "controller [1]": {"run": {"config": {"controller": [1]}}},
}


def test_aggregate_lists_runs_of_the_wrong_contents_as_unreadable(tmp_path):
    good = _planar_log(tmp_path / "good")
    bad = {}
    for i, (name, damage) in enumerate(DAMAGE.items()):
        cfg = compose_cfg([*PLANAR, f"seed={i + 1}"], tmp_path)
        bad[str(_write(tmp_path / "logs" / f"run{i}.mcap", cfg, **damage))] = name
    (tmp_path / "logs" / "good.mcap").write_bytes(good.read_bytes())
    out = aggregate.run(compose_cfg([f"aggregate.logs={tmp_path}/logs/*.mcap", "aggregate.by=[experiment]"], tmp_path))
    assert list(out["runs"]["log"]) == [str(tmp_path / "logs" / "good.mcap")]
    failed = {f["log"]: f for f in out["failed"]}
    assert set(failed) == set(bad)
    assert all(f["status"] == "UNREADABLE" and f["log"] in f["error"] for f in failed.values())
    listed = pd.read_csv(tmp_path / "results" / "aggregate" / "failed.csv")
    assert set(listed["log"]) == set(bad)


def test_a_sweep_job_whose_log_has_the_wrong_contents_is_unreadable(tmp_path):
    path = _planar_log(tmp_path, drop_solver=("t_prep_ms",))
    folder = tmp_path / "sweep"
    folder.mkdir()
    end = {"event": "end", "job": 0, "overrides": PLANAR, "status": "COMPLETED", "output": str(path)}
    (folder / "index.jsonl").write_text(json.dumps(end) + "\n")
    out = aggregate.run(compose_cfg([f"aggregate.sweep={folder}"], tmp_path))
    assert len(out["runs"]) == 0 and [f["status"] for f in out["failed"]] == ["UNREADABLE"]
    assert "t_prep_ms" in out["failed"][0]["error"]


@pytest.mark.parametrize("name", list(DAMAGE))
def test_study_lists_a_run_of_the_wrong_contents_as_unreadable(tmp_path, name):
    cfg = compose_cfg(["experiment=study_planar2", "controller=linear_mpc", "trajectory.seed=0",
                       "paths.variant=_r0"], tmp_path)  # fmt: skip
    record = {"system": "planar2", "experiment": "study_planar2", "controller": "linear_mpc", "variant": "thesis",
              "seed": 0, "log": str(common.evaluation_log_path(cfg))}  # fmt: skip
    _write(common.evaluation_log_path(cfg), cfg)
    assert study.read_run(record)["status"] == "ok"  # the undamaged run is used
    _write(common.evaluation_log_path(cfg), cfg, **DAMAGE[name])
    row = study.read_run(record)
    # the study reads no config_diff; a config whose controller is no object records no controller: another run
    want = {"config_diff [1]": "ok", "controller [1]": "mismatch"}.get(name, "unreadable")
    assert row["status"] == want, row
    if want == "unreadable":
        assert record["log"] in row["error"]


# ---- train: a collect log whose run config is no object ------------------------------------------------------------
@pytest.mark.parametrize("value", [[1], None])
def test_train_refuses_a_collect_log_whose_config_is_no_object(tmp_path, value):
    cfg = compose_cfg(["experiment=planar2_train", "gp.iterations=2"], tmp_path)
    path = _write(common.collect_log_path(cfg), cfg, stage="collect", run={"config": value})
    with pytest.raises(LogError) as err:
        train.run(cfg)
    assert str(path) in str(err.value) and "metadata 'run.config'" in str(err.value)


# ---- the reader's accessors ----------------------------------------------------------------------------------------
def test_meta_json_checks_the_type_of_a_value(tmp_path):
    path = tmp_path / "m.mcap"
    with LogWriter(path, metadata={"run": {"config": [1], "config_diff": {"a": 1}, "stage": "evaluate"},
                                   "x": {"flag": True, "n": 3, "s": '"text"'}}) as w:  # fmt: skip
        w.write("/a", 0.0, {"v": [1.0, 2.0], "b": True, "i": 2, "s": "x"})
    log = read_log(path)
    with pytest.raises(LogError) as err:  # run.config is an object by contract (META_KINDS), for every caller
        log.meta_json("run", "config")
    assert "'run.config' is JSON an array, expected an object" in str(err.value) and "gpmpc evaluate" in str(err.value)
    assert log.meta_json("run", "config", kind=object) == [1] and log.meta_json("run", "config_diff") == {"a": 1}
    assert log.meta_json("x", "n", kind=(int, float)) == 3 and log.meta_json("x", "s", kind=str) == "text"
    with pytest.raises(LogError, match="is JSON a boolean, expected an integer or a number"):
        log.meta_json("x", "flag", kind=(int, float))
    np.testing.assert_array_equal(log.scalar("/a", "i"), [2.0])
    np.testing.assert_array_equal(log.scalar("/a", "b", "boolean"), [True])
    assert log.width("/a", "v") == 2 and log.width("/a", "i") == 1
    wrong = [("v", "number", "a vector of length 2"), ("s", "boolean", "of type string"),
             ("b", "number", "of type boolean"), ("nope", "number", "has no field 'nope'")]  # fmt: skip
    for field, kind, problem in wrong:
        with pytest.raises(LogError, match=problem):
            log.scalar("/a", field, kind)
