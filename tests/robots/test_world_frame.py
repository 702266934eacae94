"""World-frame tool kinematics: numpy and CasADi agree and compose the base placement."""

import numpy as np

from gpmpc.geometry.rotations import quat_to_rotation_matrix
from gpmpc.robots.world_frame import WorldFrameKinematics
from gpmpc.stages import common
from tests.conftest import compose_cfg


def test_world_frame_composes_base_placement():
    robot = common.build_robot(compose_cfg(["experiment=ur10e_task"]))
    base = robot.prior_model
    world = WorldFrameKinematics(base, [0.1, -0.2, 1.0], [0.0, 0.0, 180.0])
    fk = world.casadi_forward_kinematics()
    rng = np.random.default_rng(1)
    for q in rng.uniform(-3, 3, (4, 6)):
        pb, qb = base.forward_kinematics(q)
        pw, qw = world.forward_kinematics(q)
        np.testing.assert_allclose(pw, [0.1 - pb[0], -0.2 - pb[1], 1.0 + pb[2]], atol=1e-12)
        Rw = quat_to_rotation_matrix(qw)
        np.testing.assert_allclose(Rw, np.diag([-1.0, -1.0, 1.0]) @ quat_to_rotation_matrix(qb), atol=1e-12)
        cp, cq = fk(q)
        np.testing.assert_allclose(np.asarray(cp).ravel(), pw, atol=1e-12)
        np.testing.assert_allclose(np.asarray(cq).ravel(), qw, atol=1e-12)
