"""Adapter payload URDF: total mass seen by Pinocchio and PyBullet, placement, caching, mass 0, config errors."""

from pathlib import Path

import numpy as np
import pinocchio as pin
import pybullet as p
import pytest

from gpmpc.errors import ConfigError, MissingInputError
from gpmpc.robots.payload import ADAPTER_LINK, urdf_with_payload

UR10E = Path(__file__).resolve().parents[2] / "data" / "robots" / "ur10e.urdf"


def _pin_mass(path: Path) -> float:
    model = pin.buildModelFromUrdf(str(path))  # fixed-jointed links are merged into their parent joint's body
    return float(sum(model.inertias[i].mass for i in range(model.njoints)))


def _pybullet_masses(path: Path) -> dict[str, float]:
    cid = p.connect(p.DIRECT)
    try:
        body = p.loadURDF(str(path), useFixedBase=True, flags=p.URDF_USE_INERTIA_FROM_FILE, physicsClientId=cid)
        out = {}
        for j in range(p.getNumJoints(body, physicsClientId=cid)):
            name = p.getJointInfo(body, j, physicsClientId=cid)[12].decode()
            out[name] = p.getDynamicsInfo(body, j, physicsClientId=cid)[0]
        return out
    finally:
        p.disconnect(physicsClientId=cid)


@pytest.mark.parametrize("mass", [0.5, 1.25])
def test_total_mass_increases_by_the_adapter_in_pinocchio_and_pybullet(mass, tmp_path):
    path = urdf_with_payload(UR10E, mass=mass, cache_dir=tmp_path)
    assert path != UR10E and path.parent == tmp_path
    assert _pin_mass(path) == pytest.approx(_pin_mass(UR10E) + mass, abs=1e-12)
    masses = _pybullet_masses(path)
    assert masses[ADAPTER_LINK] == pytest.approx(mass)
    assert sum(masses.values()) == pytest.approx(sum(_pybullet_masses(UR10E).values()) + mass)


def test_adapter_sits_at_the_offset_in_the_tool_frame(tmp_path):
    off = np.array([0.01, -0.02, 0.05])
    path = urdf_with_payload(UR10E, mass=0.5, offset=off, cache_dir=tmp_path)
    model = pin.buildModelFromUrdf(str(path))
    data = model.createData()
    q = np.array([0.3, -1.0, 1.2, -0.5, 0.8, 0.4])
    pin.framesForwardKinematics(model, data, q)
    tool, adapter = data.oMf[model.getFrameId("tool0")], data.oMf[model.getFrameId(ADAPTER_LINK)]
    np.testing.assert_allclose(adapter.translation, tool.translation + tool.rotation @ off, atol=1e-12)
    # the gravity torque changes by the adapter weight through the Jacobian of its position: J_p^T m g
    base = pin.buildModelFromUrdf(str(UR10E))
    g_diff = pin.computeGeneralizedGravity(model, data, q) - pin.computeGeneralizedGravity(base, base.createData(), q)
    J = pin.computeFrameJacobian(model, data, q, model.getFrameId(ADAPTER_LINK), pin.LOCAL_WORLD_ALIGNED)[:3]
    np.testing.assert_allclose(g_diff, J.T @ np.array([0.0, 0.0, 0.5 * 9.81]), atol=1e-9)


def test_copies_are_cached_by_content_and_mass_zero_is_the_original(tmp_path):
    a = urdf_with_payload(UR10E, mass=0.5, cache_dir=tmp_path)
    assert urdf_with_payload(UR10E, mass=0.5, cache_dir=tmp_path) == a
    assert urdf_with_payload(UR10E, mass=0.6, cache_dir=tmp_path) != a
    assert urdf_with_payload(UR10E, mass=0.5, offset=(0, 0, 0.06), cache_dir=tmp_path) != a
    assert urdf_with_payload(UR10E, mass=0.0, cache_dir=tmp_path) == UR10E
    assert not list(tmp_path.glob("*.tmp"))


@pytest.mark.parametrize(
    "kw, field",
    [
        ({"mass": -1.0}, "sim.adapter.mass"),
        ({"offset": [0.0, 0.1]}, "sim.adapter.offset"),
        ({"parent_link": "nope"}, "sim.adapter.parent_link"),
        ({"radius": 0.0}, "sim.adapter.radius"),
    ],
)
def test_config_errors_name_their_field(kw, field, tmp_path):
    with pytest.raises(ConfigError) as err:
        urdf_with_payload(UR10E, **{"mass": 0.5, **kw}, cache_dir=tmp_path)
    assert err.value.field == field


def test_missing_urdf(tmp_path):
    with pytest.raises(MissingInputError):
        urdf_with_payload(tmp_path / "none.urdf", mass=0.5, cache_dir=tmp_path)
