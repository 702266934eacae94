"""`gpmpc aggregate`: one row per run with its swept settings, the tabulate metrics, failed and unfinished jobs listed,
a grouped summary, CSV and Parquet with the same content; the sweep index a callback writes."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from gpmpc.errors import ConfigError, LogError
from gpmpc.stages import aggregate, common
from gpmpc.stages.sweep_index import INDEX, read_index
from tests.conftest import compose_cfg

from .test_known_answers import T, _write_run

_PER_OFFSET = np.sqrt(2 * (T + 1) / T)  # RMSE_q of a unit offset on both joints over the T + 1 samples (6.3)


def _run(tmp, seed: int, offset: float):
    """A hand-made planar2_train linear MPC run of T steps with a constant joint offset: RMSE_q (6.3) =
    offset * sqrt(2 (T + 1) / T)."""
    cfg = compose_cfg(["experiment=planar2_train", "controller=linear_mpc", f"seed={seed}"], tmp)
    t = np.arange(T + 1) * 0.01
    ref = np.stack([np.sin(t), np.cos(t)], axis=1)
    q, qd = ref + offset, np.zeros((T + 1, 2))
    path = common.evaluation_log_path(cfg)
    _write_run(path, cfg, t, q, qd, {"q": ref, "qd": qd}, np.hstack([q, qd])[1:], np.zeros(T, bool))
    return path


def _index(sweep, records):
    sweep.mkdir(parents=True, exist_ok=True)
    (sweep / INDEX).write_text("".join(json.dumps(r) + "\n" for r in records) + '{"cut": ')  # a torn last line


@pytest.fixture
def sweep(tmp_path):
    folder = tmp_path / "results" / "multirun" / "s"
    a, b = _run(tmp_path, 0, 0.01), _run(tmp_path, 1, 0.02)
    ov = lambda s: ["experiment=planar2_train", "controller=linear_mpc", f"seed={s}"]  # noqa: E731
    _index(
        folder,
        [
            {"event": "start", "job": 0, "overrides": ov(0)},
            {"event": "end", "job": 0, "overrides": ov(0), "status": "COMPLETED", "wall_s": 1.5, "output": str(a)},
            {"event": "start", "job": 1, "overrides": ov(1)},
            {"event": "end", "job": 1, "overrides": ov(1), "status": "COMPLETED", "wall_s": 1.2, "output": str(b)},
            {"event": "start", "job": 2, "overrides": ov(2)},
            {"event": "end", "job": 2, "overrides": ov(2), "status": "FAILED", "error": "config field 'x': bad"},
            {"event": "start", "job": 3, "overrides": ov(3)},  # killed: no end record
        ],
    )
    return tmp_path, folder


def test_sweep_rows_metrics_and_failed_jobs(sweep):
    tmp, folder = sweep
    out = aggregate.run(compose_cfg([f"aggregate.sweep={folder}", "aggregate.by=[seed]"], tmp))
    runs = out["runs"].set_index("seed")
    assert list(runs.index) == [0, 1]
    np.testing.assert_allclose(runs.loc[0, "rmse_q"], 0.01 * _PER_OFFSET, rtol=1e-9)
    np.testing.assert_allclose(runs.loc[1, "rmse_q"], 0.02 * _PER_OFFSET, rtol=1e-9)
    assert {f["job"]: f["status"] for f in out["failed"]} == {2: "FAILED", 3: "NOT_FINISHED"}
    agg = tmp / "results" / "aggregate"
    pd.testing.assert_frame_equal(
        pd.read_parquet(agg / "runs.parquet")[["seed", "rmse_q"]],
        pd.read_csv(agg / "runs.csv")[["seed", "rmse_q"]],
        rtol=1e-5,
    )
    summary = pd.read_csv(agg / "summary.csv").set_index("seed")
    np.testing.assert_allclose(summary.loc[1, "rmse_q_median"], 0.02 * _PER_OFFSET, rtol=1e-5)
    assert set(pd.read_csv(agg / "failed.csv")["job"]) == {2, 3}


def test_glob_of_logs_takes_the_swept_settings_from_each_log(sweep):
    tmp, _ = sweep
    out = aggregate.run(compose_cfg([f"aggregate.logs={tmp}/results/planar2_train/*.mcap", "aggregate.by=[seed]"], tmp))
    seeds = out["runs"]["seed"]  # seed 0 is the default: its log records no config difference
    assert seeds.dropna().tolist() == [1] and seeds.isna().sum() == 1 and not out["failed"]


def test_bad_sources_are_config_errors(tmp_path):
    with pytest.raises(ConfigError, match="exactly one"):
        aggregate.run(compose_cfg([], tmp_path))
    with pytest.raises(ConfigError, match="index.jsonl"):
        aggregate.run(compose_cfg([f"aggregate.sweep={tmp_path}"], tmp_path))
    with pytest.raises(ConfigError, match="no file matches"):
        aggregate.run(compose_cfg([f"aggregate.logs={tmp_path}/none/*.mcap"], tmp_path))


def test_a_torn_index_line_is_skipped(tmp_path):
    _index(tmp_path, [{"event": "start", "job": 0, "overrides": []}])
    assert read_index(tmp_path) == {0: {"status": "NOT_FINISHED", "job": 0, "overrides": []}}


@pytest.mark.parametrize(
    ("line", "problem"),
    [
        (b'{"event": "start", "job": "x"}', "'job' must be an integer"),
        (b"[1, 2]", "not an object"),
        (b"\xff\xfe\x00binary", "not a JSON record"),
        (b'{"event": "st', "not a JSON record"),  # cut, but other records follow: damage, not a torn end
        (b'{"job": 1, "overrides": "seed=1"}', "'overrides' must be a list"),
    ],
)
def test_a_damaged_index_line_is_a_log_error_naming_file_and_line(tmp_path, line, problem):
    good = json.dumps({"event": "start", "job": 0, "overrides": []}).encode()
    (tmp_path / INDEX).write_bytes(good + b"\n" + line + b"\n" + good + b"\n")
    with pytest.raises(LogError, match=problem) as err:
        read_index(tmp_path)
    assert err.value.path == tmp_path / INDEX and "line 2" in str(err.value) and "fix" in str(err.value)
    (tmp_path / INDEX).write_bytes(good + b"\n" + line + b"\n")  # the last line, but complete (newline): damage
    with pytest.raises(LogError, match="line 2"):
        read_index(tmp_path)
    (tmp_path / INDEX).write_bytes(good + b"\n" + line)  # an unterminated last line: a cut write, skipped
    assert list(read_index(tmp_path)) == [0]
    with pytest.raises(LogError):  # through the stage: exit code 2, nothing written
        (tmp_path / INDEX).write_bytes(line + b"\n" + good + b"\n")
        aggregate.run(compose_cfg([f"aggregate.sweep={tmp_path}"], tmp_path))
    assert not (tmp_path / "results" / "aggregate").exists()


@pytest.mark.parametrize("by", ["[experiment,experiment]", "experiment", "[seed,nonexistent]"])
def test_bad_group_columns_are_config_errors_before_anything_is_written(sweep, by):
    tmp, folder = sweep
    with pytest.raises(ConfigError) as err:
        aggregate.run(compose_cfg([f"aggregate.sweep={folder}", f"aggregate.by={by}"], tmp))
    assert err.value.field == "aggregate.by"
    assert not (tmp / "results" / "aggregate").exists()


def test_a_glob_of_no_run_logs_is_a_config_error(tmp_path):
    (tmp_path / "notes").mkdir()
    (tmp_path / "notes" / "a.txt").write_text("not a log\n")
    (tmp_path / "notes" / "b.mcap").write_bytes(b"\x00" * 10)
    with pytest.raises(ConfigError, match="none of the 2 files matching") as err:
        aggregate.run(compose_cfg([f"aggregate.logs={tmp_path}/notes/*"], tmp_path))
    assert err.value.field == "aggregate.logs"
    assert not (tmp_path / "results" / "aggregate").exists()
