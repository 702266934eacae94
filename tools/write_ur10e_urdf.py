"""Write data/robots/ur10e.urdf (true model) and data/robots/ur10e_prior.urdf (prior model) from a parameter yaml.

Usage (run once; the URDFs are committed, nothing reads the yaml at run time)::

    python tools/write_ur10e_urdf.py PATH/TO/ur10e_parameters.yaml [--out data/robots]

The yaml is the ROS1 ``ur_description`` UR10e model (links, joints, fixed frames base/flange/tool0) described in
data/robots/README.md. Choices made here:

* Joint position/velocity/effort limits are Table 6.7 of the thesis (|q| <= 360 deg on every joint, so the elbow
  gets +-2 pi instead of the artificial ROS +-pi); velocity and effort agree with the yaml.
* Links without an inertial in ROS (frame-only links) get mass ``--frame-mass`` and inertia ``--frame-inertia``
  explicitly, because PyBullet gives a link without <inertial> 1 kg and unit inertia.
* The prior model differs from the true one only in wrist_3_link: mass and inertia of Table 6.8 (about doubled).
* Joint damping is left at zero in both files: the viscous friction F_v of the true model is a config knob
  (conf/robot/ur10e.yaml) applied by gpmpc.robots.rigid_body, not by the URDF.
* Visual primitives (``MATERIALS``, ``VISUALS``: cylinders along the links, a sphere at tool0), identical in both
  files, so that Foxglove's URDF layer draws the arm. They do not affect the dynamics; no collision geometry.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import Any

import yaml

# Table 6.7: q_max [deg], qd_max [deg/s], tau_max [N m], joints 1..6.
TABLE_6_7 = {
    "shoulder_pan_joint": (360.0, 120.0, 330.0),
    "shoulder_lift_joint": (360.0, 120.0, 330.0),
    "elbow_joint": (360.0, 180.0, 150.0),
    "wrist_1_joint": (360.0, 180.0, 56.0),
    "wrist_2_joint": (360.0, 180.0, 56.0),
    "wrist_3_joint": (360.0, 180.0, 56.0),
}
LAST_LINK = "wrist_3_link"
# Table 6.8, prior column: m6 [kg], I6xx, I6yy, I6zz [kg m^2] (about twice the true 0.202 / 1.444e-4 / 2.045e-4).
PRIOR_LAST_LINK = {"mass": 0.4, "ixx": 3.0e-4, "iyy": 3.0e-4, "izz": 4.0e-4}
# Order of links and joints in the written file (kinematic order, as in ur_description).
LINK_ORDER = [
    "base_link",
    "base_link_inertia",
    "shoulder_link",
    "upper_arm_link",
    "forearm_link",
    "wrist_1_link",
    "wrist_2_link",
    "wrist_3_link",
    "base",
    "flange",
    "tool0",
]
JOINT_ORDER = [
    "base_link-base_link_inertia",
    "shoulder_pan_joint",
    "shoulder_lift_joint",
    "elbow_joint",
    "wrist_1_joint",
    "wrist_2_joint",
    "wrist_3_joint",
    "base_link-base_fixed_joint",
    "wrist_3-flange",
    "flange-tool0",
]
# Visual geometry, display only: visuals do NOT affect the dynamics (no <inertial> depends on them, no collision
# geometry). Sizes follow the joint offsets. MATERIALS: name -> rgba, written once at the top of <robot>.
# VISUALS: link -> list of (shape, size, xyz, rpy, material); size is (radius, length) for a cylinder (along its
# local z), (radius,) for a sphere. Links not listed have no visual.
MATERIALS = {"ur_grey": (0.75, 0.75, 0.78, 1.0), "ur_blue": (0.35, 0.55, 0.8, 1.0), "ur_orange": (1.0, 0.55, 0.1, 1.0)}
_Z, _ALONG_X, _ALONG_Y = (0.0, 0.0, 0.0), (0.0, math.pi / 2, 0.0), (math.pi / 2, 0.0, 0.0)  # cylinder axis turns
VISUALS = {
    "base_link_inertia": [("cylinder", (0.09, 0.1807), (0.0, 0.0, 0.09035), _Z, "ur_grey")],
    "shoulder_link": [("cylinder", (0.09, 0.15), (0.0, 0.0, 0.0), _Z, "ur_blue")],
    "upper_arm_link": [
        ("cylinder", (0.075, 0.25), (0.0, 0.0, 0.1), _Z, "ur_blue"),
        ("cylinder", (0.06, 0.6127), (-0.30635, 0.0, 0.175), _ALONG_X, "ur_grey"),
        ("cylinder", (0.065, 0.25), (-0.6127, 0.0, 0.1), _Z, "ur_blue"),
    ],
    "forearm_link": [
        ("cylinder", (0.05, 0.57155), (-0.285775, 0.0, 0.04), _ALONG_X, "ur_grey"),
        ("cylinder", (0.045, 0.15), (-0.57155, 0.0, 0.1), _Z, "ur_grey"),
    ],
    "wrist_1_link": [
        ("cylinder", (0.045, 0.12), (0.0, 0.0, 0.0), _Z, "ur_blue"),
        ("cylinder", (0.04, 0.11985), (0.0, -0.059925, 0.0), _ALONG_Y, "ur_grey"),
    ],
    "wrist_2_link": [
        ("cylinder", (0.045, 0.12), (0.0, 0.0, 0.0), _Z, "ur_blue"),
        ("cylinder", (0.04, 0.11655), (0.0, 0.058275, 0.0), _ALONG_Y, "ur_grey"),
    ],
    "wrist_3_link": [("cylinder", (0.045, 0.04), (0.0, 0.0, -0.02), _Z, "ur_blue")],
    "tool0": [("sphere", (0.02,), (0.0, 0.0, 0.0), _Z, "ur_orange")],
}
_SIZE_ATTRS = {"cylinder": ("radius", "length"), "sphere": ("radius",)}


def _vec(v: list[float]) -> str:
    return " ".join(repr(float(x)) for x in v)


def _inertial(link: dict[str, Any], frame_mass: float, frame_inertia: float) -> list[str]:
    if link["has_inertial"]:
        m, o, i = float(link["mass"]), link["inertial_origin"], link["inertia"]
    else:  # frame-only link: tiny explicit inertial so PyBullet does not invent 1 kg
        m, o = frame_mass, {"xyz": [0.0, 0.0, 0.0], "rpy": [0.0, 0.0, 0.0]}
        i = {"ixx": frame_inertia, "ixy": 0.0, "ixz": 0.0, "iyy": frame_inertia, "iyz": 0.0, "izz": frame_inertia}
    inertia = " ".join(f'{k}="{float(i[k])!r}"' for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz"))
    return [
        "    <inertial>",
        f'      <origin xyz="{_vec(o["xyz"])}" rpy="{_vec(o["rpy"])}"/>',
        f'      <mass value="{m!r}"/>',
        f"      <inertia {inertia}/>",
        "    </inertial>",
    ]


def _visuals(link: str) -> list[str]:
    out = []
    for shape, size, xyz, rpy, material in VISUALS.get(link, []):
        attrs = " ".join(f'{k}="{float(v)!r}"' for k, v in zip(_SIZE_ATTRS[shape], size, strict=True))
        out += [
            "    <visual>",
            f'      <origin xyz="{_vec(xyz)}" rpy="{_vec(rpy)}"/>',
            f"      <geometry><{shape} {attrs}/></geometry>",
            f'      <material name="{material}"/>',
            "    </visual>",
        ]
    return out


def _joint(j: dict[str, Any]) -> list[str]:
    lines = [
        f'  <joint name="{j["name"]}" type="{j["type"]}">',
        f'    <parent link="{j["parent"]}"/>',
        f'    <child link="{j["child"]}"/>',
        f'    <origin xyz="{_vec(j["origin"]["xyz"])}" rpy="{_vec(j["origin"]["rpy"])}"/>',
    ]
    if j["type"] == "revolute":
        q_max, qd_max, tau_max = TABLE_6_7[j["name"]]
        q, qd = math.radians(q_max), math.radians(qd_max)
        lines += [
            f'    <axis xyz="{_vec(j["axis"])}"/>',
            f'    <limit lower="{-q!r}" upper="{q!r}" velocity="{qd!r}" effort="{tau_max!r}"/>',
            '    <dynamics damping="0.0" friction="0.0"/>',
        ]
    return [*lines, "  </joint>"]


def urdf_text(params: dict[str, Any], prior: bool, frame_mass: float = 1e-6, frame_inertia: float = 1e-9) -> str:
    """URDF of the true (``prior=False``) or prior model (Table 6.8 last link) as a string."""
    links = {k: dict(v) for k, v in params["links"].items()}
    if prior:
        last = dict(links[LAST_LINK])
        last["mass"] = PRIOR_LAST_LINK["mass"]
        last["inertia"] = {**last["inertia"], **{k: PRIOR_LAST_LINK[k] for k in ("ixx", "iyy", "izz")}}
        links[LAST_LINK] = last
    which = "PRIOR model: wrist_3_link mass/inertia of Table 6.8 (prior)" if prior else "TRUE model (Table 6.8 true)"
    out = [
        '<?xml version="1.0"?>',
        "<!-- Generated by tools/write_ur10e_urdf.py from ur10e_parameters.yaml (ROS1 ur_description UR10e). -->",
        f"<!-- {which}. Limits: Table 6.7. Do not edit by hand; see data/robots/README.md. -->",
        f'<robot name="{params["model"]["robot"]}">',
    ]
    out += [f'  <material name="{m}"><color rgba="{_vec(rgba)}"/></material>' for m, rgba in MATERIALS.items()]
    for name in LINK_ORDER:
        out += [
            f'  <link name="{name}">',
            *_inertial(links[name], frame_mass, frame_inertia),
            *_visuals(name),
            "  </link>",
        ]
    for name in JOINT_ORDER:
        out += _joint(params["joints"][name])
    return "\n".join([*out, "</robot>", ""])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("params", type=Path, help="ur10e_parameters.yaml")
    ap.add_argument("--out", type=Path, default=Path("data/robots"), help="output folder")
    ap.add_argument("--frame-mass", type=float, default=1e-6, help="mass of frame-only links [kg]")
    ap.add_argument("--frame-inertia", type=float, default=1e-9, help="principal inertia of frame-only links [kg m^2]")
    a = ap.parse_args()
    params = yaml.safe_load(a.params.read_text())
    a.out.mkdir(parents=True, exist_ok=True)
    for fname, prior in (("ur10e.urdf", False), ("ur10e_prior.urdf", True)):
        (a.out / fname).write_text(urdf_text(params, prior, a.frame_mass, a.frame_inertia))


if __name__ == "__main__":
    main()
