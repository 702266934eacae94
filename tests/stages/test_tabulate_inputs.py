"""What `gpmpc tabulate` refuses: logs of another stage or cut short (gpmpc/stages/run_log_checks.py), a missing or
malformed thesis reference table, experiments and controllers that do not exist."""

from __future__ import annotations

import numpy as np
import pytest
from omegaconf import OmegaConf

from gpmpc.errors import ConfigError, LogError
from gpmpc.stages import common, tabulate
from tests.conftest import compose_cfg, tabulate_only
from tests.stages.test_known_answers import T, _write_run


def _run(tmp, stage="evaluate", reference_rows=None):
    cfg = compose_cfg(["experiment=ur10e_joint", "controller=linear_mpc"], tmp)
    t = np.arange(T + 1) * float(cfg.sim.control_period)
    q = 0.1 * np.sin(t[:, None] + np.arange(6))
    path = common.evaluation_log_path(cfg)
    ref = {"q": q, "qd": np.zeros_like(q)}
    _write_run(path, cfg, t, q, np.zeros_like(q), ref, np.hstack([q, q])[1:], np.zeros(T, bool), stage, reference_rows)
    return path


def _tabulate(tmp, *extra):
    return tabulate.run(compose_cfg([*tabulate_only("ur10e_joint"), "tabulate.experiments={ur10e_joint:[linear_mpc]}",
                                     *extra], tmp))  # fmt: skip


def test_a_collect_log_in_place_of_an_evaluation_is_refused(tmp_path):
    path = _run(tmp_path, stage="collect")
    with pytest.raises(LogError) as err:
        _tabulate(tmp_path)
    assert str(path) in str(err.value) and "not by `gpmpc evaluate`" in str(err.value)


def test_a_log_with_a_topic_cut_short_is_refused_with_the_topic_named(tmp_path):
    path = _run(tmp_path, reference_rows=T // 2)
    with pytest.raises(LogError) as err:
        _tabulate(tmp_path)
    assert str(path) in str(err.value) and "'/reference' has 100 messages" in str(err.value)


@pytest.mark.parametrize(
    "content, problem",
    [
        (None, "no file at"),
        (b"", "no readable CSV"),
        (b"\x89PNG\r\n\x1a\n\x00\xff\xfe", "no readable CSV"),
        (b"a,b\n1,2\n", "has no column(s) ['experiment', 'controller', 'source']"),
        (b"experiment,controller,source,rmse_q\nur10e_joint,linear_mpc,thesis,abc\n", "'rmse_q' on line 2 holds 'abc'"),
    ],
)
def test_a_missing_or_malformed_reference_table_names_the_setting(tmp_path, content, problem):
    path = tmp_path / "ref.csv"
    if content is not None:
        path.write_bytes(content)
    with pytest.raises(ConfigError) as err:
        tabulate.reference_rows(str(path))
    assert err.value.field == "tabulate.reference_table" and problem in str(err.value)
    assert tabulate.reference_rows(None).empty  # null: no thesis rows, deliberately


def test_the_default_reference_table_is_found_from_any_working_directory(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    rows = tabulate.reference_rows("data/reference/thesis_tables.csv")
    assert len(rows) > 10 and set(rows["source"]) == {"thesis"}


@pytest.mark.parametrize(
    "plan, field",
    [
        ({"planar2_test": ["linear_mpc", "foo_mpc"]}, "tabulate.experiments.planar2_test"),
        ({"nosuch": ["linear_mpc"]}, "tabulate.experiments"),
    ],
)
def test_unknown_experiments_and_controllers_are_named(plan, field):
    with pytest.raises(ConfigError) as err:
        tabulate.tabulation_plan(OmegaConf.create({"experiments": plan}))
    assert err.value.field == field


@pytest.mark.parametrize(
    "override, field",
    [
        ("tabulate.emulated=[nosuch]", "tabulate.emulated"),
        (
            "tabulate.tables=[{id: x, title: y, experiments: [nosuch], metric: rmse_q}]",
            "tabulate.tables[0].experiments",
        ),
    ],
)
def test_unknown_experiments_in_emulated_and_tables_are_named(tmp_path, override, field):
    _run(tmp_path)
    with pytest.raises(ConfigError) as err:
        _tabulate(tmp_path, override)
    assert err.value.field == field
