"""Checks of a URDF (and SRDF) file before Pinocchio reads it.

:func:`check_urdf` reads the file with the standard XML parser and raises one
:class:`~robots.errors.ConfigError` (key ``robot.urdf``) when

* the file is larger than :data:`MAX_ROBOT_FILE_BYTES` (checked before it is read);
* the model would be larger than :data:`MAX_LINKS` links, :data:`MAX_JOINTS` joints or
  :data:`MAX_DOF` degrees of freedom: Pinocchio's ``Data`` grows with the cube of the
  degrees of freedom of a chain (150 joints: 0.3 GB, 300: 1.8 GB, 600: more than 24 GB),
  so the bound is checked before any model or ``Data`` is built;
* an ``<inertial>`` is not physical: its mass and its inertia entries must be finite
  numbers, the mass positive (zero only for a massless marker link whose inertia is
  zero too), and its rotational inertia positive definite and meeting the triangle
  inequality (each principal moment at most the sum of the other two), both within
  :data:`INERTIA_TOLERANCE`. urdfdom would load an unparsable ``mass="nan"`` as a
  massless link and a negative mass as given, and print its complaint to stderr only.

The numbers are the URDF's own units: kg, m, kg m^2.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from robots.errors import ConfigError

MAX_ROBOT_FILE_BYTES = 4 << 20
"""A URDF or SRDF larger than this [bytes] (4 MiB) is refused before it is read (the
largest of example-robot-data, TIAGo dual, has 210 kB)."""
MAX_LINKS = 1000
"""At most this many ``<link>`` elements in a URDF."""
MAX_JOINTS = 1000
"""At most this many ``<joint>`` elements in a URDF (fixed ones included)."""
MAX_DOF = 100
"""At most this many degrees of freedom of the URDF's moving joints (revolute,
continuous, prismatic: 1; planar: 3; floating: 6). A 100-joint chain's Pinocchio Data
takes about 0.1 GB; B1 + Z1 has 19."""
INERTIA_TOLERANCE = 1e-5
"""Smallest violation [kg m^2] of positive definiteness or of the triangle inequality
that refuses an inertial. Exporters write placeholder inertials just below it (B1's
``base``: 1e-6 kg with every inertia entry 1e-6, principal moments 0, 0, 3e-6), whose
effect on these robots is far below what the controllers resolve."""
JOINT_DOF = {"fixed": 0, "revolute": 1, "continuous": 1, "prismatic": 1, "planar": 3,
             "floating": 6}
"""Degrees of freedom of each URDF joint type."""
INERTIA_KEYS = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")


def check_file_size(path: Path, key: str, value: str) -> None:
    """ConfigError on ``key`` unless ``path`` holds at most :data:`MAX_ROBOT_FILE_BYTES`."""
    try:
        size = Path(path).stat().st_size
    except OSError as exc:
        raise ConfigError(key, value, f"cannot be read: {exc.strerror}") from None
    if size > MAX_ROBOT_FILE_BYTES:
        raise ConfigError(key, value, f"has {size} bytes, more than the "
                          f"{MAX_ROBOT_FILE_BYTES} ({MAX_ROBOT_FILE_BYTES >> 20} MiB) a robot "
                          "description may have (robots.urdf_checks.MAX_ROBOT_FILE_BYTES)")


def check_urdf(path: Path, key: str = "robot.urdf", value: str | None = None) -> None:
    """Raise ConfigError on ``key`` (with ``value``, default the path) unless the URDF at
    ``path`` is within the size bounds and every inertial is physical (module docs)."""
    value = str(path) if value is None else value
    check_file_size(path, key, value)
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as exc:
        raise ConfigError(key, value, f"is not a loadable URDF: XML error: {exc}") from None
    except OSError as exc:
        raise ConfigError(key, value, f"cannot be read: {exc.strerror}") from None
    if root.tag != "robot":
        raise ConfigError(key, value, f"is not a loadable URDF: its root element is "
                          f"<{root.tag}>, not <robot>")
    links, joints = root.findall("link"), root.findall("joint")
    if len(links) > MAX_LINKS:
        raise ConfigError(key, value, f"has {len(links)} links; at most {MAX_LINKS} are "
                          "loaded (robots.urdf_checks.MAX_LINKS)")
    if len(joints) > MAX_JOINTS:
        raise ConfigError(key, value, f"has {len(joints)} joints; at most {MAX_JOINTS} are "
                          "loaded (robots.urdf_checks.MAX_JOINTS)")
    dof = sum(JOINT_DOF.get(str(j.get("type")), 0) for j in joints)
    if dof > MAX_DOF:
        raise ConfigError(key, value, f"has {dof} degrees of freedom; at most {MAX_DOF} are "
                          "loaded (robots.urdf_checks.MAX_DOF): the dynamics' memory "
                          "grows with their cube")
    for link in links:
        inertial = link.find("inertial")
        if inertial is not None:
            problem = inertial_problem(inertial)
            if problem:
                raise ConfigError(key, value, f"link {link.get('name')!r}: {problem}")


def _number(text: str | None, what: str) -> float:
    """``text`` as a finite float; ValueError naming ``what`` otherwise."""
    try:
        x = float(text) if text is not None else math.nan
    except ValueError:
        x = math.nan
    if not math.isfinite(x):
        raise ValueError(f"{what} {text!r} is not a finite number" if text is not None
                         else f"has no {what}")
    return x


def inertial_problem(inertial: ET.Element) -> str:
    """What is unphysical about one ``<inertial>`` element, or ``""`` (module docs)."""
    try:
        mass_element = inertial.find("mass")
        mass = _number(None if mass_element is None else mass_element.get("value"),
                       "<mass value>")
        origin = inertial.find("origin")
        if origin is not None:
            for attribute in ("xyz", "rpy"):
                for x in (origin.get(attribute) or "0 0 0").split():
                    _number(x, f"<origin {attribute}> entry")
        element = inertial.find("inertia")
        entries = {k: _number(element.get(k), f"<inertia {k}>") if element is not None
                   else 0.0 for k in INERTIA_KEYS}
    except ValueError as exc:
        return f"<inertial> {exc}"
    if mass < 0.0:
        return f"<inertial> mass {mass:g} kg is negative"
    e = entries
    inertia = np.array([[e["ixx"], e["ixy"], e["ixz"]], [e["ixy"], e["iyy"], e["iyz"]],
                        [e["ixz"], e["iyz"], e["izz"]]])
    moments = np.linalg.eigvalsh(inertia)
    if mass == 0.0:
        if np.abs(moments).max() > INERTIA_TOLERANCE:
            return ("<inertial> mass is 0 kg but its inertia is not zero (principal moments "
                    f"{_moments(moments)} kg m^2): give the link its mass")
        return ""
    if moments[0] < -INERTIA_TOLERANCE:
        return (f"<inertia> is not positive definite (principal moments {_moments(moments)} "
                "kg m^2)")
    if moments[2] > moments[0] + moments[1] + INERTIA_TOLERANCE:
        return (f"<inertia> violates the triangle inequality (principal moments "
                f"{_moments(moments)} kg m^2: the largest exceeds the sum of the other two)")
    return ""


def _moments(moments: np.ndarray) -> str:
    return ", ".join(f"{m:.3g}" for m in moments)
