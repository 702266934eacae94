"""Write data/robots/space3.urdf: free-floating satellite base + 3-DOF anthropomorphic arm of thesis §6.4.

Usage (run once; the URDF is committed, nothing runs this at run time)::

    python tools/write_space3_urdf.py [--out data/robots]

All numbers are constants below, taken from Tables 6.16-6.18. Choices made here:

* The root link ``base`` is the satellite (a 0.5 x 0.5 x 1.0 m box, 25 kg); its link frame is its centre of mass
  (the geometric centre), so a free-flyer velocity of the root is the base twist at the base COM (eq. 5.42).
* Joint 1 sits on the top face centre (0, 0, 0.5). Link 1 is a 0.2 m column along z, so the shoulder axis (joint 2)
  is 0.2 m above the face: a deviation from d_1 = 0 of Table 6.16, implied by l_1 = 0.2 m of Table 6.17.
  alpha_1 = pi/2 is the rpy (pi/2, 0, 0) of joint 2; links 2 and 3 extend along their x.
* Link inertias are Table 6.17 about each link COM, with the inertia frame's z along the link (for links 2 and 3
  the inertial origin is turned by rpy (0, pi/2, 0)), EXCEPT the axial I_zz of the links: as printed (160e-3 and
  320e-3 kg m^2) they violate the triangle inequality I_xx + I_yy >= I_zz, so no mass distribution has them and
  PyBullet replaces such an inertia by ZERO ("Bad inertia tensor properties"). We read them as 1.60e-3 and 3.20e-3
  (decimal point lost): the solid cylinders of radius 0.04 m that reproduce the printed I_xx of links 2 and 3
  exactly (m (3 r^2 + l^2) / 12 = 8.493e-2) have I_zz = m r^2 / 2 = 3.2e-3 (link 2, 3) and 1.6e-3 (link 1).
  ``--as-printed`` writes the printed values instead (Pinocchio accepts them; PyBullet does not).
* The tool link ``ee`` (fixed joint at the tip of link 3) carries an explicit tiny inertial (``--frame-mass``,
  ``--frame-inertia``), because PyBullet gives a link without <inertial> 1 kg and unit inertia.
* Joint limits are Table 6.18 (|q| <= pi, 2 pi, 2 pi; velocity 1.5 rad/s; effort 10 N m). No <dynamics>: the
  viscous friction F_v of Table 6.18 is a config knob (conf/robot/space3.yaml), applied explicitly.
* Visual geometry only (a box for the base, cylinders for the links), no collision geometry.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

# Table 6.17: base box size (x, y, z) [m], mass [kg], principal inertia (Ixx, Iyy, Izz) [kg m^2] about its COM.
BASE = {"size": (0.5, 0.5, 1.0), "mass": 25.0, "inertia": (2.604, 2.604, 1.042)}
# Table 6.17 links: length l [m], mass [kg], inertia (Ixx, Iyy, Izz) [kg m^2] in a COM frame with z along the link.
# I_zz is the physically realisable reading (see above); PRINTED_IZZ are the values as printed in Table 6.17.
LINKS = {
    "link1": {"length": 0.2, "mass": 2.0, "inertia": (3.413e-2, 3.413e-2, 1.60e-3)},
    "link2": {"length": 0.5, "mass": 4.0, "inertia": (8.493e-2, 8.493e-2, 3.20e-3)},
    "link3": {"length": 0.5, "mass": 4.0, "inertia": (8.493e-2, 8.493e-2, 3.20e-3)},
}
PRINTED_IZZ = {"link1": 160e-3, "link2": 320e-3, "link3": 320e-3}
# Table 6.18: q_max [rad], qd_max [rad/s], tau_max [N m] per joint.
LIMITS = {"joint1": (math.pi, 1.5, 10.0), "joint2": (2 * math.pi, 1.5, 10.0), "joint3": (2 * math.pi, 1.5, 10.0)}
# Kinematic chain (Table 6.16 with the 0.2 m column of link 1): joint -> (parent, child, xyz, rpy).
JOINTS = {
    "joint1": ("base", "link1", (0.0, 0.0, 0.5), (0.0, 0.0, 0.0)),
    "joint2": ("link1", "link2", (0.0, 0.0, 0.2), (math.pi / 2, 0.0, 0.0)),
    "joint3": ("link2", "link3", (0.5, 0.0, 0.0), (0.0, 0.0, 0.0)),
    "ee_joint": ("link3", "ee", (0.5, 0.0, 0.0), (0.0, 0.0, 0.0)),
}
LINK_RADIUS = 0.04  # [m], visual cylinders only


def _vec(v) -> str:
    return " ".join(repr(float(x)) for x in v)


def _inertial(mass: float, xyz, rpy, diag) -> list[str]:
    ixx, iyy, izz = (float(d) for d in diag)
    return [
        "    <inertial>",
        f'      <origin xyz="{_vec(xyz)}" rpy="{_vec(rpy)}"/>',
        f'      <mass value="{float(mass)!r}"/>',
        f'      <inertia ixx="{ixx!r}" ixy="0.0" ixz="0.0" iyy="{iyy!r}" iyz="0.0" izz="{izz!r}"/>',
        "    </inertial>",
    ]


def _visual(xyz, rpy, geometry: str) -> list[str]:
    return [
        "    <visual>",
        f'      <origin xyz="{_vec(xyz)}" rpy="{_vec(rpy)}"/>',
        f"      <geometry>{geometry}</geometry>",
        "    </visual>",
    ]


def _link_inertia(name: str, as_printed: bool) -> tuple[float, float, float]:
    ixx, iyy, izz = LINKS[name]["inertia"]
    return (ixx, iyy, PRINTED_IZZ[name]) if as_printed else (ixx, iyy, izz)


def _link(name: str, frame_mass: float, frame_inertia: float, as_printed: bool = False) -> list[str]:
    out = [f'  <link name="{name}">']
    if name == "base":
        out += _inertial(BASE["mass"], (0, 0, 0), (0, 0, 0), BASE["inertia"])
        out += _visual((0, 0, 0), (0, 0, 0), f'<box size="{_vec(BASE["size"])}"/>')
    elif name == "link1":  # column along the link's z
        p = LINKS[name]
        half = (0.0, 0.0, p["length"] / 2)
        out += _inertial(p["mass"], half, (0, 0, 0), _link_inertia(name, as_printed))
        out += _visual(half, (0, 0, 0), f'<cylinder radius="{LINK_RADIUS!r}" length="{p["length"]!r}"/>')
    elif name in LINKS:  # links 2, 3 along the link's x: inertia (and cylinder) z turned onto x
        p = LINKS[name]
        half, turn = (p["length"] / 2, 0.0, 0.0), (0.0, math.pi / 2, 0.0)
        out += _inertial(p["mass"], half, turn, _link_inertia(name, as_printed))
        out += _visual(half, turn, f'<cylinder radius="{LINK_RADIUS!r}" length="{p["length"]!r}"/>')
    else:  # frame-only tool link: tiny explicit inertial so PyBullet does not invent 1 kg
        out += _inertial(frame_mass, (0, 0, 0), (0, 0, 0), (frame_inertia,) * 3)
    return [*out, "  </link>"]


def _joint(name: str) -> list[str]:
    parent, child, xyz, rpy = JOINTS[name]
    kind = "revolute" if name in LIMITS else "fixed"
    out = [
        f'  <joint name="{name}" type="{kind}">',
        f'    <parent link="{parent}"/>',
        f'    <child link="{child}"/>',
        f'    <origin xyz="{_vec(xyz)}" rpy="{_vec(rpy)}"/>',
    ]
    if kind == "revolute":
        q, qd, tau = LIMITS[name]
        out += [
            '    <axis xyz="0.0 0.0 1.0"/>',
            f'    <limit lower="{-q!r}" upper="{q!r}" velocity="{qd!r}" effort="{tau!r}"/>',
        ]
    return [*out, "  </joint>"]


def urdf_text(frame_mass: float = 1e-6, frame_inertia: float = 1e-9, as_printed: bool = False) -> str:
    """The space manipulator URDF as a string (``as_printed``: link I_zz exactly as printed in Table 6.17)."""
    out = [
        '<?xml version="1.0"?>',
        "<!-- Generated by tools/write_space3_urdf.py (thesis Tables 6.16-6.18). Do not edit by hand; -->",
        "<!-- see data/robots/README.md. Root link 'base' = satellite, frame at its centre of mass. -->",
        "<!-- Link I_zz: "
        + (
            "as printed in Table 6.17 (not physically realisable)"
            if as_printed
            else "1.6e-3 / 3.2e-3, the realisable reading of Table 6.17"
        )
        + ". -->",
        '<robot name="space3">',
    ]
    for name in ("base", *LINKS, "ee"):
        out += _link(name, frame_mass, frame_inertia, as_printed)
    for name in JOINTS:
        out += _joint(name)
    return "\n".join([*out, "</robot>", ""])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("data/robots"), help="output folder")
    ap.add_argument("--frame-mass", type=float, default=1e-6, help="mass of the frame-only tool link [kg]")
    ap.add_argument("--frame-inertia", type=float, default=1e-9, help="principal inertia of the tool link [kg m^2]")
    ap.add_argument("--as-printed", action="store_true", help="link I_zz as printed in Table 6.17 (PyBullet rejects)")
    a = ap.parse_args()
    a.out.mkdir(parents=True, exist_ok=True)
    (a.out / "space3.urdf").write_text(urdf_text(a.frame_mass, a.frame_inertia, a.as_printed))


if __name__ == "__main__":
    main()
