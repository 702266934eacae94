"""`gpmpc train` on several collect logs (train_collect_variants): the samples of each appended, each log checked."""

from __future__ import annotations

import shutil

import numpy as np
import pytest

from gpmpc.errors import ConfigError, LogError, MissingInputError
from gpmpc.gp.artifact import load_gp
from gpmpc.stages import common, rollout, train
from tests.conftest import compose_cfg

TINY = ["experiment=planar2_train", "experiment.duration=0.4", "gp.iterations=20", "gp.log_every=10"]
TINY += ["progress_every=0", "controller.mpc.codegen.enabled=false"]


@pytest.fixture(scope="module")
def two_logs(tmp_path_factory):
    """Two collect runs with different seeds (paths.variant=_a, _b)."""
    tmp = tmp_path_factory.mktemp("sources")
    rollout.run_collect(compose_cfg([*TINY, "paths.variant=_a"], tmp))
    rollout.run_collect(compose_cfg([*TINY, "seed=1", "paths.variant=_b"], tmp))
    return tmp


def test_training_on_two_collect_logs_appends_their_samples(two_logs):
    tmp = two_logs
    one, _ = train.training_data(compose_cfg([*TINY, "paths.variant=_a"], tmp), "planar2_train")
    other, _ = train.training_data(compose_cfg([*TINY, "paths.variant=_b"], tmp), "planar2_train")
    cfg = compose_cfg([*TINY, "train_collect_variants=[_a,_b]", "paths.variant=_both"], tmp)
    both, sources = train.training_data(cfg, "planar2_train")
    np.testing.assert_array_equal(both.Z, np.concatenate([one.Z, other.Z]))
    np.testing.assert_array_equal(both.Y, np.concatenate([one.Y, other.Y]))
    assert [s.rsplit("/", 1)[-1] for s in sources] == ["collect_a.mcap", "collect_b.mcap"]
    out = train.run(cfg)
    gp = load_gp(out["path"])
    assert out["path"].endswith("gp_svgp_both.npz") and gp.metadata["source_log"] == sources
    assert gp.metadata["num_samples"] == both.num_samples


def test_bad_collect_variants_are_refused_with_the_fix(two_logs, tmp_path):
    tmp = two_logs
    with pytest.raises(ConfigError, match="train_collect_variants"):
        train.training_data(compose_cfg([*TINY, "train_collect_variants=[]"], tmp), "planar2_train")
    with pytest.raises(MissingInputError, match="_nope"):
        train.training_data(compose_cfg([*TINY, "train_collect_variants=[_nope]"], tmp), "planar2_train")
    # a log under another variant's name: its recorded variant says what it is
    shutil.copy(
        common.collect_log_path(compose_cfg([*TINY, "paths.variant=_b"], tmp)),
        tmp / "data/planar2_train/collect_c.mcap",
    )
    with pytest.raises(LogError, match="variant"):
        train.training_data(compose_cfg([*TINY, "train_collect_variants=[_c]"], tmp), "planar2_train")
