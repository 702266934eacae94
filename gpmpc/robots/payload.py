"""Unmodelled tool payload on the TRUE robot (thesis §6.3: an adapter "with unknown dynamical properties").

:func:`urdf_with_payload` writes a copy of a URDF with one extra link ``adapter`` (a solid sphere of the given mass,
centre at ``offset`` in the parent link's frame) fixed to the tool flange link. The copy lives in a cache folder,
named by a hash of the source URDF text and every argument, so repeated runs reuse it and different payloads never
collide. Only the simulator loads it: the robot's own controller and the MPC prior keep the URDF without it.
"""

from __future__ import annotations

import hashlib
import json
import tempfile
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from gpmpc.atomic import atomic_path
from gpmpc.errors import ArtifactError, ConfigError, MissingInputError

ADAPTER_LINK = "adapter"


def _payload_args(mass: float, offset: Sequence[float], radius: float) -> tuple[float, np.ndarray, float]:
    if not (np.isfinite(mass) and mass >= 0):
        raise ConfigError("sim.adapter.mass", f"must be a finite mass >= 0 [kg], got {mass}", "use 0 for no adapter")
    off = np.asarray(list(offset), dtype=float).reshape(-1)
    if off.shape != (3,) or not np.all(np.isfinite(off)):
        raise ConfigError(
            "sim.adapter.offset",
            f"needs 3 finite values [m], got {off.tolist()}",
            "e.g. [0, 0, 0.05]: 5 cm along the tool z axis",
        )
    if not (np.isfinite(radius) and radius > 0):
        raise ConfigError("sim.adapter.radius", f"must be positive [m], got {radius}")
    return float(mass), off, float(radius)


def add_payload_link(root: ET.Element, *, parent_link: str, mass: float, offset: np.ndarray, radius: float) -> None:
    """Add link ``adapter`` (sphere of ``mass`` [kg], ``radius`` [m]) fixed to ``parent_link`` at ``offset`` (3,) [m]
    (parent frame) to the parsed URDF ``root`` in place."""
    links = {ln.get("name") for ln in root.findall("link")}
    if parent_link not in links:
        raise ConfigError(
            "sim.adapter.parent_link",
            f"no link '{parent_link}' in the URDF",
            f"choose one of {sorted(n for n in links if n)}",
        )
    if ADAPTER_LINK in links:
        raise ConfigError(
            "sim.adapter.parent_link",
            f"the URDF already has a link '{ADAPTER_LINK}'",
            "use the URDF without the payload",
        )
    i = 0.4 * mass * radius**2  # solid sphere about its centre: (2/5) m r^2 [kg m^2]
    link = ET.SubElement(root, "link", name=ADAPTER_LINK)
    inertial = ET.SubElement(link, "inertial")
    ET.SubElement(inertial, "origin", xyz="0 0 0", rpy="0 0 0")
    ET.SubElement(inertial, "mass", value=repr(mass))
    ET.SubElement(inertial, "inertia", ixx=repr(i), iyy=repr(i), izz=repr(i), ixy="0", ixz="0", iyz="0")
    joint = ET.SubElement(root, "joint", name=f"{parent_link}-{ADAPTER_LINK}", type="fixed")
    ET.SubElement(joint, "parent", link=parent_link)
    ET.SubElement(joint, "child", link=ADAPTER_LINK)
    ET.SubElement(joint, "origin", xyz=" ".join(repr(float(v)) for v in offset), rpy="0 0 0")


def urdf_with_payload(
    urdf_path: str | Path,
    *,
    mass: float = 0.5,
    offset: Sequence[float] = (0.0, 0.0, 0.05),
    parent_link: str = "tool0",
    radius: float = 0.03,
    cache_dir: str | Path | None = None,
) -> Path:
    """Path of ``urdf_path`` with a payload of ``mass`` [kg] at ``offset`` [m] in ``parent_link``'s frame.

    Args:
        urdf_path: source URDF (not modified).
        mass: adapter mass [kg]; 0 returns ``urdf_path`` itself (no adapter).
        offset: adapter centre of mass (3,) in the ``parent_link`` frame [m] (default 5 cm along the tool z axis).
        parent_link: link the adapter is fixed to (the UR10e tool flange frame ``tool0``).
        radius: radius of the solid sphere whose inertia the adapter gets [m].
        cache_dir: folder of the written copies; None = ``<system temp>/gpmpc_urdf``.
    """
    mass, off, radius = _payload_args(mass, offset, radius)
    src = Path(urdf_path)
    if not src.is_file():
        raise MissingInputError(src, "the robot description (data/robots/*.urdf)")
    if mass == 0.0:
        return src
    text = src.read_text()
    key = json.dumps({"urdf": text, "mass": mass, "offset": off.tolist(), "parent": parent_link, "r": radius})
    digest = hashlib.sha256(key.encode()).hexdigest()[:16]
    folder = Path(cache_dir) if cache_dir is not None else Path(tempfile.gettempdir()) / "gpmpc_urdf"
    out = folder / f"{src.stem}_payload_{digest}.urdf"
    if out.is_file():
        return out
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise ArtifactError(src, f"not valid XML: {exc}") from exc
    add_payload_link(root, parent_link=parent_link, mass=mass, offset=off, radius=radius)
    folder.mkdir(parents=True, exist_ok=True)
    with atomic_path(out) as tmp:  # parallel runs never read half a file
        tmp.write_text(ET.tostring(root, encoding="unicode"))
    return out
