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


# ---- GP artifacts: controller=gp_mpc loads only a GP trained for its experiment, method and variant ------------
GP_RUN = ["experiment=planar2_test", "controller=gp_mpc", "controller.mpc.codegen.enabled=false", "progress_every=0"]


@pytest.fixture(scope="module")
def tiny_gps():
    """Small seeded GPs of planar2's shape (D = 6 inputs [q, qd, u], P = 2 outputs), one per method."""
    from gpmpc.gp import GPDataset, fit_gp

    rng = np.random.default_rng(0)
    Z = rng.normal(size=(40, 6))
    Y = np.stack([np.sin(Z[:, 0]), Z[:, 1] * Z[:, 5]], axis=1) + 0.05 * rng.normal(size=(40, 2))
    data = GPDataset(Z, Y, [f"z{i}" for i in range(6)], ["d1", "d2"])
    return {
        "svgp": fit_gp(data, "svgp", num_inducing=5, iterations=5)[0],
        "exact": fit_gp(data, "exact", iterations=2)[0],
    }


def save_artifact(model, cfg, **training):
    """``model`` saved where ``cfg``'s GP-MPC loads its GP, with this training metadata (a None value: dropped)."""
    from gpmpc.gp import load_gp

    path = common.gp_source_path(cfg)
    path.parent.mkdir(parents=True, exist_ok=True)
    copy = load_gp(model.save(path))
    for key, value in training.items():
        copy.metadata.pop(key, None) if value is None else copy.metadata.update({key: value})
    copy.save(path)
    return load_gp(path), path


def gp_cfg(tmp, *extra):
    return compose_cfg([*GP_RUN, *extra], tmp)


def expected_training(cfg):
    return {"experiment": "planar2_train", "variant": common.path_variant(cfg, "train"), "seed": 0}


def test_the_gp_of_this_run_is_accepted(tmp_path, tiny_gps):
    from gpmpc.stages.provenance import check_gp_artifact

    for extra in ([], ["paths.variant=_h"]):
        cfg = gp_cfg(tmp_path, *extra)
        gp, path = save_artifact(tiny_gps["svgp"], cfg, **expected_training(cfg))
        check_gp_artifact(cfg, gp, path, "gpmpc train experiment=planar2_train gp=svgp")
    cfg = gp_cfg(tmp_path, "paths.variant=_old")  # written before the variant was recorded: not checked for it
    gp, path = save_artifact(tiny_gps["svgp"], cfg, **{**expected_training(cfg), "variant": None})
    check_gp_artifact(cfg, gp, path, "gpmpc train experiment=planar2_train gp=svgp")


@pytest.mark.parametrize(
    "extra, edit, why",
    [
        ([], {"experiment": "ur10e_joint"}, "trained on experiment 'ur10e_joint', not 'planar2_train'"),
        ([], {"method": "exact"}, "GP method is 'exact', not 'svgp'"),  # an exact GP under the SVGP's name
        (["paths.variant=_h"], {"variant": "_z"}, "variant is '_z', not '_h'"),  # another variant's GP copied over
        ([], {"experiment": None}, "no provenance"),  # written by hand: no training metadata
    ],
)
def test_gp_mpc_refuses_a_foreign_gp(tmp_path, tiny_gps, extra, edit, why):
    from gpmpc.errors import ArtifactError
    from gpmpc.stages import rollout

    cfg = gp_cfg(tmp_path, *extra)
    edit = dict(edit)
    model = tiny_gps[edit.pop("method", "svgp")]
    _, path = save_artifact(model, cfg, **{**expected_training(cfg), **edit})
    with pytest.raises(ArtifactError, match=why) as err:
        rollout.build_controller(cfg, common.build_robot(cfg))
    assert str(path) in str(err.value) and "allow_foreign_inputs=true" in err.value.fix
    assert "gpmpc train experiment=planar2_train gp=svgp" in err.value.fix
    if extra:
        assert "paths.variant=_h" in err.value.fix


def test_deliberate_reuse_of_a_foreign_gp_is_possible_and_said(tmp_path, tiny_gps, capsys):
    from gpmpc.stages.provenance import check_gp_artifact

    cfg = gp_cfg(tmp_path, "allow_foreign_inputs=true")
    gp, path = save_artifact(tiny_gps["svgp"], cfg, **{**expected_training(cfg), "experiment": "ur10e_joint"})
    check_gp_artifact(cfg, gp, path, "gpmpc train experiment=planar2_train gp=svgp")
    err = capsys.readouterr().err
    assert f"warning: using {path}" in err and "ur10e_joint" in err
