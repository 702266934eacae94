"""Rigid-body rotation representations (thesis §2.1, Appendix A); quaternions are scalar first [w, x, y, z]."""

from gpmpc.geometry.rotations import (
    ca_quat_conjugate,
    ca_quat_error_vector,
    ca_quat_product,
    ca_quat_to_rotation_matrix,
    ca_rotation_matrix_to_quat,
    euler_zyx_to_quat,
    quat_canonical,
    quat_conjugate,
    quat_error_vector,
    quat_exp,
    quat_inverse,
    quat_log,
    quat_normalize,
    quat_power,
    quat_product,
    quat_rotate,
    quat_to_euler_zyx,
    quat_to_rotation_matrix,
    quat_to_rotvec,
    rotation_matrix_to_quat,
    rotation_matrix_to_rotvec,
    rotvec_to_quat,
    rotvec_to_rotation_matrix,
    skew,
    slerp,
)

__all__ = [
    "ca_quat_conjugate", "ca_quat_error_vector", "ca_quat_product", "ca_quat_to_rotation_matrix",
    "ca_rotation_matrix_to_quat", "euler_zyx_to_quat", "quat_canonical", "quat_conjugate", "quat_error_vector",
    "quat_exp", "quat_inverse", "quat_log", "quat_normalize", "quat_power", "quat_product", "quat_rotate",
    "quat_to_euler_zyx", "quat_to_rotation_matrix", "quat_to_rotvec", "rotation_matrix_to_quat",
    "rotation_matrix_to_rotvec", "rotvec_to_quat", "rotvec_to_rotation_matrix", "skew", "slerp",
]
