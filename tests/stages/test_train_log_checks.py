"""`gpmpc train` refuses collect logs of valid structure but bad content (train.trajectory_from_log): empty topics,
vector lengths off the joint count, message counts off the collect layout (T+1 states, T inputs), and times that
are not strictly increasing, not on the t_s grid or where states and inputs do not line up."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from mcap.writer import Writer
from omegaconf import OmegaConf

from gpmpc.errors import LogError
from gpmpc.logs.reader import read_log
from gpmpc.logs.schema import TopicSchema
from gpmpc.logs.writer import LIBRARY, LogWriter
from gpmpc.stages import common, train
from tests.conftest import compose_cfg

TS = 0.01
T = 40
META = {"run": {"stage": "collect", "experiment": "planar2_train"}}
FIX = "gpmpc collect experiment=planar2_train"
REAL = Path(__file__).resolve().parents[2] / "data" / "planar2_train" / "collect.mcap"


def grid(n: int, ts: float = TS) -> np.ndarray:
    return ts * np.arange(n)


def write_log(
    path: Path,
    t_x: np.ndarray,
    t_u: np.ndarray,
    *,
    nq: int = 2,
    nqd: int | None = None,
    nu: int | None = None,
    metadata=META,
    seed: int = 0,
) -> Path:
    """A log with /state/measured {k, q (nq), qd (nqd)} at times t_x and /control/u {u (nu)} at times t_u."""
    rng = np.random.default_rng(seed)
    with LogWriter(path, metadata=metadata) as w:
        for k, t in enumerate(t_x):
            w.write("/state/measured", float(t), {"k": k, "q": rng.normal(size=nq), "qd": rng.normal(size=nqd or nq)})
        for t in t_u:
            w.write("/control/u", float(t), {"u": rng.normal(size=nu or nq)})
    return path


def refusal(path: Path, ts: float = TS) -> str:
    with pytest.raises(LogError) as err:
        train.dataset_from_log(read_log(path), ts)
    text = str(err.value)
    assert str(path) in text and FIX in text and err.value.exit_code == 2
    return text


def test_a_well_formed_log_passes(tmp_path):
    path = write_log(tmp_path / "ok.mcap", grid(T + 1), grid(T))
    data = train.dataset_from_log(read_log(path), TS)
    assert data.Z.shape == (T, 6) and data.Y.shape == (T, 2)


def test_a_log_on_a_shifted_epoch_with_nanosecond_times_passes(tmp_path):
    """Times from any start t_0, each rounded to whole ns (as MCAP stores them), are on the grid."""
    t0 = 12.345
    t_x = np.round((t0 + grid(T + 1, 0.015)) * 1e9) / 1e9
    path = write_log(tmp_path / "ok.mcap", t_x, t_x[:-1])
    assert train.dataset_from_log(read_log(path), 0.015).num_samples == T


@pytest.mark.skipif(not REAL.exists(), reason="no data/planar2_train/collect.mcap")
def test_the_genuine_collect_log_passes():
    log = read_log(REAL)
    x, u = train.trajectory_from_log(log, 0.01)
    assert x.shape == (len(log.topic("/state/measured")), 4) and u.shape == (x.shape[0] - 1, 2)


def test_an_input_topic_without_messages_is_refused(tmp_path):
    path = tmp_path / "empty.mcap"
    with open(path, "wb") as f:  # a registered /control/u channel without messages (LogWriter cannot write one)
        w = Writer(f, enable_crcs=True, enable_data_crcs=True)
        w.start(profile="", library=LIBRARY)
        w.add_metadata("run", META["run"])
        ids = {}
        for topic, msg in (("/state/measured", {"q": [0.0, 0.0], "qd": [0.0, 0.0]}), ("/control/u", {"u": [0.0, 0.0]})):
            schema = TopicSchema.infer(path, topic, msg, {})
            sid = w.register_schema(schema.name, "jsonschema", schema.schema_bytes())
            ids[topic] = w.register_channel(topic, "json", sid)
        for k in range(3):
            ns = k * 10_000_000
            data = json.dumps({"q": [0.0, 0.0], "qd": [0.0, 0.0]}).encode()
            w.add_message(ids["/state/measured"], log_time=ns, publish_time=ns, data=data, sequence=k)
        w.finish()
    assert "topic '/control/u' has no messages" in refusal(path)


@pytest.mark.parametrize(
    "kw, text",
    [
        ({"nu": 3}, "'/control/u.u' has length 3 but '/state/measured.q' has 2"),
        ({"nqd": 3}, "'/state/measured.qd' has length 3 but '/state/measured.q' has 2"),
    ],
)
def test_vectors_off_the_joint_count_are_refused(tmp_path, kw, text):
    assert text in refusal(write_log(tmp_path / "len.mcap", grid(T + 1), grid(T), **kw))


@pytest.mark.parametrize(
    "t_x, t_u, text",
    [
        (grid(T + 1), grid(T)[::2], f"'/state/measured' has {T + 1} messages and '/control/u' {T // 2}"),
        (grid(T), grid(T), f"'/state/measured' has {T} messages and '/control/u' {T}"),
        (grid(1), grid(1), "'/state/measured' has 1 messages and '/control/u' 1"),
    ],
    ids=["every-other-input-dropped", "no-final-state", "one-state"],
)
def test_message_counts_off_the_collect_layout_are_refused(tmp_path, t_x, t_u, text):
    assert text in refusal(write_log(tmp_path / "count.mcap", t_x, t_u))


def test_repeated_times_are_refused(tmp_path):
    t_x = grid(T + 1)
    t_x[5] = t_x[4]
    assert "'/state/measured' times are not strictly increasing: row 5" in refusal(
        write_log(tmp_path / "dup.mcap", t_x, grid(T))
    )


def test_alternate_states_shifted_by_a_second_are_refused(tmp_path):
    t_x = grid(T + 1)
    t_x[1::2] += 1.0
    assert "'/state/measured' times are not evenly spaced at t_s = 0.01 s" in refusal(
        write_log(tmp_path / "shift.mcap", t_x, grid(T))
    )


def test_a_log_of_another_sampling_time_is_refused(tmp_path):
    path = write_log(tmp_path / "ts.mcap", grid(T + 1, 0.02), grid(T, 0.02))
    assert "not evenly spaced at t_s = 0.01 s: row 1 at t = 0.02 s, expected 0.01 s" in refusal(path)


def test_inputs_that_do_not_line_up_with_the_states_are_refused(tmp_path):
    path = write_log(tmp_path / "align.mcap", grid(T + 1), grid(T) + TS / 2)
    assert "'/control/u' row 0 at t = 0.005 s does not line up with '/state/measured' row 0" in refusal(path)


def test_sub_tolerance_jitter_is_accepted_and_above_it_refused(tmp_path):
    rng = np.random.default_rng(3)
    t_x = 1.0 + grid(T + 1) + rng.uniform(-1e-6, 1e-6, T + 1)  # 1 us << 1e-3 t_s = 10 us
    ok = write_log(tmp_path / "jitter.mcap", t_x, t_x[:-1])
    assert train.dataset_from_log(read_log(ok), TS).num_samples == T
    t_x[7] += 5e-5
    assert "row 7" in refusal(write_log(tmp_path / "bad.mcap", t_x, t_x[:-1]))


def test_train_stage_refuses_a_bad_collect_log_and_writes_nothing(tmp_path):
    """End to end: `gpmpc train` on a collect log of genuine provenance but 3-vector inputs (the planar2 arm has 2
    joints) stops with the LogError (exit code 2) before it trains; no GP artifact or training log is written."""
    cfg = compose_cfg(["experiment=planar2_train", "progress_every=0", "paths.variant=_bad"], tmp_path)
    ts = float(cfg.sim.control_period)
    run = {**META["run"], "config": OmegaConf.to_container(cfg, resolve=True), "variant": "_bad"}
    src = common.collect_log_path(cfg)
    src.parent.mkdir(parents=True)
    write_log(src, grid(T + 1, ts), grid(T, ts), nu=3, metadata={"run": run})
    with pytest.raises(LogError, match=r"'/control/u\.u' has length 3 but '/state/measured\.q' has 2") as err:
        train.run(cfg)
    assert str(src) in str(err.value) and FIX in str(err.value) and err.value.exit_code == 2
    assert not common.gp_artifact_path(cfg).exists() and not common.gp_training_log_path(cfg).exists()
