"""Inputs checked against their recorded provenance: a foreign log never silently replaces the training data."""

from __future__ import annotations

import numpy as np
import pytest

from gpmpc import closed_loop as ch
from gpmpc.errors import LogError
from gpmpc.logs.reader import read_log
from gpmpc.logs.writer import LogWriter
from gpmpc.stages import common, train
from gpmpc.stages.provenance import check_collect_log
from tests.conftest import compose_cfg

STEPS = 30
TINY = ["gp.iterations=5", "gp.log_every=5", "progress_every=0"]


def write(path, metadata, nq: int = 2, ts: float = 0.01) -> None:
    rng = np.random.default_rng(0)
    with LogWriter(path, metadata=metadata) as w:
        for k in range(STEPS + 1):
            w.write(ch.T_MEASURED, k * ts, {"k": k, "q": rng.normal(size=nq), "qd": rng.normal(size=nq)})
            if k < STEPS:
                w.write(ch.T_U, k * ts, {"u": rng.normal(size=nq)})


def train_cfg(tmp, *extra):
    return compose_cfg(["experiment=planar2_train", *TINY, *extra], tmp)


def test_the_collect_log_of_this_run_is_accepted(tmp_path):
    cfg = train_cfg(tmp_path)
    path = common.collect_log_path(cfg)
    write(path, common.run_metadata(cfg, "collect"))
    check_collect_log(cfg, read_log(path), "planar2_train")


@pytest.mark.parametrize(
    "source, stage, nq, why",
    [
        (["experiment=planar2_test"], "collect", 2, "experiment 'planar2_test'"),  # another experiment's data
        (["experiment=planar2_train"], "evaluate", 2, "gpmpc evaluate"),  # an evaluation log: no excitation
        (["experiment=ur10e_joint"], "collect", 6, "robot is 'ur10e'"),  # another robot
        (["experiment=planar2_train", "seed=4"], "collect", 2, "variant"),  # other settings
        (None, None, 2, "no provenance"),  # not written by gpmpc
    ],
)
def test_train_refuses_a_foreign_log(tmp_path, source, stage, nq, why):
    cfg = train_cfg(tmp_path)
    path = common.collect_log_path(cfg)
    meta = {} if source is None else common.run_metadata(compose_cfg([*source, *TINY], tmp_path), stage)
    write(path, meta, nq=nq)
    with pytest.raises(LogError, match=why) as err:
        train.run(cfg)
    assert "allow_foreign_inputs=true" in err.value.fix
    assert not common.gp_artifact_path(cfg).exists()


def test_deliberate_reuse_is_possible_and_said(tmp_path, capsys):
    cfg = train_cfg(tmp_path, "allow_foreign_inputs=true")
    path = common.collect_log_path(cfg)
    write(path, common.run_metadata(compose_cfg(["experiment=planar2_test", *TINY], tmp_path), "collect"))
    train.run(cfg)
    assert "warning: using" in capsys.readouterr().err and common.gp_artifact_path(cfg).exists()
