"""Foxglove topics of closed-loop logs: schemas, frame tree, forward kinematics, epoch log time, descriptions."""

from __future__ import annotations

import json
import time
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from mcap.reader import make_reader

from gpmpc.errors import LogError
from gpmpc.logs import LogWriter, read_log
from gpmpc.logs.foxglove import FoxgloveRecorder
from gpmpc.logs.frames import robot_frames
from gpmpc.stages import common, rollout
from tests.conftest import compose_cfg

EPOCH_2020_NS = 1_577_836_800 * 10**9
FOXGLOVE_TOPICS = {
    "/tf": "foxglove.FrameTransforms",
    "/ee_pose": "foxglove.PoseInFrame",
    "/ee_reference": "foxglove.PoseInFrame",
    "/reference_path": "foxglove.PosesInFrame",
}
TINY = ["experiment.duration=0.1", "progress_every=0", "controller.mpc.codegen.enabled=false"]


# ---------------------------------------------------------------------- helpers (independent of gpmpc.logs)
def decode(path: Path) -> dict[str, dict[str, Any]]:
    """topic -> {schema name, schema (decoded), messages [(log_time, publish_time, payload)]} via the mcap package."""
    out: dict[str, dict[str, Any]] = {}
    with path.open("rb") as fh:
        for schema, channel, message in make_reader(fh).iter_messages(log_time_order=True):
            entry = out.setdefault(
                channel.topic, {"schema_name": schema.name, "schema": json.loads(schema.data), "messages": []}
            )
            entry["messages"].append((message.log_time, message.publish_time, json.loads(message.data)))
    return out


def rot(q: dict[str, float]) -> np.ndarray:
    """Rotation matrix of a Foxglove {x, y, z, w} quaternion."""
    x, y, z, w = q["x"], q["y"], q["z"], q["w"]
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def wxyz_rot(quat: np.ndarray) -> np.ndarray:
    return rot({"w": quat[0], "x": quat[1], "y": quat[2], "z": quat[3]})


def chain(transforms: list[dict], frame: str) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """Pose (p, R) of ``frame`` in the root by composing parent -> child transforms; and the frames passed."""
    by_child = {tf["child_frame_id"]: tf for tf in transforms}
    p, R, passed = np.zeros(3), np.eye(3), [frame]
    while frame in by_child:
        tf = by_child[frame]
        Rp = rot(tf["rotation"])
        p = np.array([tf["translation"][k] for k in "xyz"]) + Rp @ p
        R = Rp @ R
        frame = tf["parent_frame_id"]
        passed.append(frame)
    return p, R, passed


def undescribed_fields(topics: dict[str, dict[str, Any]]) -> list[str]:
    """topic.field of every field of our own (non-Foxglove) schemas without a description naming a unit."""
    missing = []
    for topic, entry in topics.items():
        if entry["schema_name"].startswith("foxglove."):
            continue
        for name, prop in entry["schema"]["properties"].items():
            text = prop.get("description", "")
            if not ("[" in text and "]" in text):
                missing.append(f"{topic}.{name}")
    return missing


def urdf_links(path: Path) -> set[str]:
    return {link.get("name") for link in ET.parse(path).getroot().iter("link")}


def check_tree(transforms: list[dict], links: set[str]) -> None:
    children = [tf["child_frame_id"] for tf in transforms]
    assert len(children) == len(set(children))  # one parent per frame
    assert set(children) == links
    for child in children:
        assert chain(transforms, child)[2][-1] == "world", child


def pose_of(msg: dict) -> tuple[np.ndarray, np.ndarray]:
    pose = msg["pose"]
    return np.array([pose["position"][k] for k in "xyz"]), rot(pose["orientation"])


# ---------------------------------------------------------------------- a real collect run (planar arm)
@pytest.fixture(scope="module")
def planar_run(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("foxglove")
    cfg = compose_cfg(["experiment=planar2_train", *TINY], tmp)
    before = time.time_ns()
    path = Path(rollout.run_collect(cfg)["path"])
    return cfg, path, decode(path), (before, time.time_ns())


def test_collect_log_carries_the_foxglove_topics(planar_run):
    _, _, topics, _ = planar_run
    for topic, name in FOXGLOVE_TOPICS.items():
        assert topics[topic]["schema_name"] == name == topics[topic]["schema"]["title"]
    tf_schema = topics["/tf"]["schema"]["properties"]["transforms"]["items"]["properties"]
    assert list(tf_schema) == ["timestamp", "parent_frame_id", "child_frame_id", "translation", "rotation"]
    assert list(tf_schema["rotation"]["properties"]) == ["x", "y", "z", "w"]
    steps = len(topics["/control/u"]["messages"])
    assert len(topics["/tf"]["messages"]) == len(topics["/ee_pose"]["messages"]) == steps + 1
    assert len(topics["/reference_path"]["messages"]) == 1


def test_planar_frames_compose_to_the_forward_kinematics(planar_run):
    cfg, _, topics, _ = planar_run
    arm = common.build_robot(cfg)
    states = topics["/state/true"]["messages"]
    refs = topics["/reference"]["messages"]
    for (ns, _, tf_msg), (ns_q, _, state), (_, _, ee), (_, _, ref), (_, _, ee_ref) in zip(
        topics["/tf"]["messages"],
        states,
        topics["/ee_pose"]["messages"],
        refs,
        topics["/ee_reference"]["messages"],
        strict=True,
    ):
        assert ns == ns_q
        check_tree(tf_msg["transforms"], {"link1", "link2", "ee"})
        p, R, _ = chain(tf_msg["transforms"], "ee")
        q = np.asarray(state["q"])
        np.testing.assert_allclose(p, [*arm.true_model.forward_kinematics(q), 0.0], atol=1e-9)
        np.testing.assert_allclose(R[:2, 0], [np.cos(q.sum()), np.sin(q.sum())], atol=1e-9)
        pe, Re = pose_of(ee)
        np.testing.assert_allclose(pe, p, atol=1e-9)
        np.testing.assert_allclose(Re, R, atol=1e-9)
        pr, _ = pose_of(ee_ref)
        np.testing.assert_allclose(pr[:2], arm.true_model.forward_kinematics(np.asarray(ref["q"])), atol=1e-9)
    path = topics["/reference_path"]["messages"][0][2]["poses"]
    assert len(path) == len(states)  # r_0 .. r_steps
    first = topics["/ee_reference"]["messages"][0][2]["pose"]
    np.testing.assert_allclose([path[0]["position"][c] for c in "xyz"], [first["position"][c] for c in "xyz"])


def test_log_time_is_an_epoch_and_the_reader_keeps_simulation_time(planar_run):
    cfg, path, topics, (before, after) = planar_run
    log = read_log(path)
    offset = int(log.metadata["clock"]["log_time_offset_ns"])
    assert EPOCH_2020_NS < before <= offset <= after
    ts = float(cfg.sim.control_period)
    measured = log.topic("/state/measured")
    np.testing.assert_allclose(measured["t"], measured["k"] * ts, rtol=0, atol=1e-12)  # t = simulation time
    for (log_time, publish_time, msg), k in zip(topics["/state/measured"]["messages"], measured["k"], strict=True):
        assert log_time == publish_time == offset + round(k * ts * 1e9)
        assert msg["k"] == k
    for log_time, _, msg in topics["/tf"]["messages"]:
        for tf in msg["transforms"]:
            assert tf["timestamp"]["sec"] * 10**9 + tf["timestamp"]["nsec"] == log_time
    assert set(log.foreign) == set(FOXGLOVE_TOPICS) and not set(log.topics) & set(FOXGLOVE_TOPICS)


def test_every_field_of_our_topics_has_a_description(planar_run, tmp_path):
    _, _, topics, _ = planar_run
    assert undescribed_fields(topics) == []
    assert topics["/state/measured"]["schema"]["properties"]["q"]["description"] == "measured joint positions [rad]"
    with LogWriter(tmp_path / "bare.mcap") as log:  # the check can fail: a field nobody described
        log.write("/state/measured", 0.0, {"q": [0.0], "new_field": 1.0})
    assert undescribed_fields(decode(tmp_path / "bare.mcap")) == ["/state/measured.new_field"]


# ---------------------------------------------------------------------- URDF robots, recorder fed directly
def _record(tmp_path: Path, robot: Any, qs: np.ndarray, bases: np.ndarray | None) -> dict[str, dict[str, Any]]:
    path = tmp_path / "log.mcap"
    nq = qs.shape[1]
    with LogWriter(path, time_offset_ns=EPOCH_2020_NS + 123) as log:
        rec = FoxgloveRecorder(
            log, robot_frames(robot), state_topic="/state/true", reference_topic="/reference", base_topic="/base/state"
        )
        rec.write_reference_path(np.hstack([qs, np.zeros_like(qs)]), "joint", nq, None if bases is None else bases[0])
        for k, q in enumerate(qs):
            log.write("/state/true", 0.01 * k, {"q": q, "qd": np.zeros(nq)})
            log.write("/reference", 0.01 * k, {"q": q[::-1].copy(), "qd": np.zeros(nq)})
            if bases is not None:
                log.write("/base/state", 0.01 * k, {"p": bases[k, :3], "quat": bases[k, 3:]})
        rec.finish()
    return decode(path)


@pytest.mark.parametrize("experiment", ["ur10e_joint", "space_joint"])
def test_urdf_frames_compose_to_the_forward_kinematics(experiment, tmp_path):
    cfg = compose_cfg([f"experiment={experiment}"], tmp_path)
    robot = common.build_robot(cfg)
    rng = np.random.default_rng(3)
    qs = rng.uniform(-np.pi, np.pi, (5, robot.nq))
    floating = experiment.startswith("space")
    bases = None
    if floating:
        quats = rng.normal(size=(5, 4))
        bases = np.hstack([rng.normal(size=(5, 3)), quats / np.linalg.norm(quats, axis=1, keepdims=True)])
    topics = _record(tmp_path, robot, qs, bases)
    urdf = Path(robot.true_model.urdf_path)
    tool = robot.true_model.tool_frame
    messages = topics["/tf"]["messages"]
    assert len(messages) == len(qs)
    for k, (ns, _, msg) in enumerate(messages):
        assert ns == EPOCH_2020_NS + 123 + round(0.01 * k * 1e9)
        check_tree(msg["transforms"], urdf_links(urdf))
        p, R, passed = chain(msg["transforms"], tool)
        base = None if bases is None else bases[k]
        p_fk, quat_fk = robot.kinematics.forward_kinematics(qs[k], *([] if base is None else [base]))
        np.testing.assert_allclose(p, p_fk, atol=1e-9)
        np.testing.assert_allclose(R, wxyz_rot(quat_fk), atol=1e-9)
        if floating:  # world -> base is the base pose
            root = next(tf for tf in msg["transforms"] if tf["parent_frame_id"] == "world")
            np.testing.assert_allclose([root["translation"][c] for c in "xyz"], base[:3], atol=1e-12)
        pe, Re = pose_of(topics["/ee_pose"]["messages"][k][2])
        np.testing.assert_allclose(pe, p, atol=1e-9)
        np.testing.assert_allclose(Re, R, atol=1e-9)
        ref_fk = robot.kinematics.forward_kinematics(qs[k][::-1].copy(), *([] if base is None else [base]))
        np.testing.assert_allclose(pose_of(topics["/ee_reference"]["messages"][k][2])[0], ref_fk[0], atol=1e-9)
        assert passed[-1] == "world" and len(passed) > robot.nq + 1
    path = topics["/reference_path"]["messages"][0][2]
    assert path["frame_id"] == "world" and len(path["poses"]) == len(qs)


def test_ur10e_urdfs_draw_every_moving_link():
    root = Path(__file__).resolve().parents[2] / "data" / "robots"
    for name in ("ur10e.urdf", "ur10e_prior.urdf", "space3.urdf"):
        tree = ET.parse(root / name).getroot()
        moving = {j.find("child").get("link") for j in tree.iter("joint") if j.get("type") != "fixed"}
        drawn = {link.get("name") for link in tree.iter("link") if link.find("visual") is not None}
        assert moving <= drawn, (name, moving - drawn)


# ---------------------------------------------------------------------- writer / reader rules
def test_foreign_topics_are_kept_apart(tmp_path):
    with LogWriter(tmp_path / "a.mcap") as log:
        log.write("/a", 0.0, {"x": 1.0})
        with pytest.raises(LogError, match="not a foreign schema"):
            log.write_foreign("/b", 0.0, {"x": {"y": 1}}, "my.Schema", {})
        with pytest.raises(LogError, match="already an own-schema topic"):
            log.write_foreign("/a", 0.0, {"x": {"y": 1}}, "foxglove.X", {})
        with pytest.raises(LogError, match="reserved schema name"):
            log.write("/foxglove/x", 0.0, {"x": 1.0})
        log.write_foreign("/b", 0.5, {"x": {"y": 1}}, "foxglove.X", {"title": "foxglove.X"})
    data = read_log(tmp_path / "a.mcap")
    assert list(data.topics) == ["/a"] and data.foreign == {"/b": "foxglove.X"}
    assert "clock" not in data.metadata  # no offset: no clock record, times as before
    assert decode(tmp_path / "a.mcap")["/b"]["messages"][0][0] == 500_000_000


def _without_time(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _without_time(v) for k, v in value.items() if k != "timestamp"}
    if isinstance(value, list):
        return [_without_time(v) for v in value]
    return value


def test_same_config_gives_the_same_log_up_to_timing(planar_run, tmp_path):
    cfg, path, topics, _ = planar_run
    again = Path(rollout.run_collect(compose_cfg(["experiment=planar2_train", *TINY], tmp_path))["path"])
    a, b = read_log(path), read_log(again)
    assert a.metadata["clock"] != b.metadata["clock"]  # the epoch offset is a timing field
    for topic, frame in a.topics.items():
        cols = [c for c in frame.columns if not c.startswith("t_") or c == "t"]
        assert frame[cols].equals(b.topics[topic][cols]), topic
    other = decode(again)
    for topic in FOXGLOVE_TOPICS:
        assert [_without_time(m[2]) for m in topics[topic]["messages"]] == [
            _without_time(m[2]) for m in other[topic]["messages"]
        ]
