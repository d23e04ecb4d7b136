"""Contact frames by name, by pattern, or found in the model.

``robot.contact_frames`` lists the frames that stand on the ground. Each entry is a frame
name, or a shell-style pattern (``*``, ``?``, ``[...]``, matched case-insensitively:
``"*_foot"`` finds ``FL_foot`` as well as ANYmal's ``LF_FOOT``), or the single entry
``"auto"``: every frame whose name ends in ``foot`` (any case) with no other such frame
below it in the kinematic tree (ANYmal's ``LF_ADAPTER_TO_FOOT`` sits above ``LF_FOOT``).
example-robot-data alone spells feet ``FL_foot``, ``LF_FOOT``, ``lf_foot`` and
``HL_FOOT``, so a pattern or ``auto`` saves reading the URDF.

Frames found by a pattern are put in the order the gaits expect, front-left,
front-right, rear-left, rear-right, by where they stand in the start configuration
(x forward, y left, in the root body's frame) when there are four; names given one by one
keep the order given.
"""

from __future__ import annotations

import fnmatch
import itertools

import numpy as np
import pinocchio as pin

from robots.errors import ConfigError, close_matches

AUTO = "auto"
"""The ``contact_frames`` entry that finds the feet (see the module docstring)."""

_PATTERN_CHARACTERS = set("*?[")


def is_pattern(entry: str) -> bool:
    """Whether a ``contact_frames`` entry is a pattern (or ``auto``) rather than a name."""
    return entry == AUTO or bool(_PATTERN_CHARACTERS & set(entry))


def expand_contact_frames(model: pin.Model, entries: tuple[str, ...],
                          q: np.ndarray) -> tuple[str, ...]:
    """The contact frames' names for ``entries`` (see the module docstring), at the start
    configuration ``q``; raises ConfigError naming ``robot.contact_frames`` for a pattern
    that matches no frame, or ``auto`` that finds none."""
    if not any(is_pattern(e) for e in entries):
        return tuple(entries)
    names = _frame_names(model)
    found: list[str] = []
    for i, entry in enumerate(entries):
        if entry == AUTO:
            if len(entries) != 1:
                raise ConfigError("robot.contact_frames", list(entries),
                                  f"'{AUTO}' must be the only entry")
            matches = _leaf_feet(model)
            if not matches:
                raise ConfigError("robot.contact_frames", AUTO, "found no frame whose name "
                                  "ends in 'foot': name the feet (or give a pattern)")
        elif is_pattern(entry):
            matches = [n for n in names if fnmatch.fnmatchcase(n.lower(), entry.lower())]
            if not matches:
                raise ConfigError(f"robot.contact_frames[{i}]", entry,
                                  "matches no frame of the URDF"
                                  + close_matches(entry.strip("*?"), names))
        else:
            matches = [entry]
        found += [m for m in matches if m not in found]
    return _gait_order(model, tuple(found), q)


def _frame_names(model: pin.Model) -> list[str]:
    """Every frame's name once, in the model's order."""
    return list(dict.fromkeys(f.name for f in model.frames))


def _leaf_feet(model: pin.Model) -> list[str]:
    """Frames named ``...foot`` with no other such frame below them."""
    candidates = [i for i, f in enumerate(model.frames) if f.name.lower().endswith("foot")]
    above: set[int] = set()
    for i in candidates:
        parent = model.frames[i].parentFrame
        while parent != 0:  # mark every candidate this one hangs below
            above.add(parent)
            parent = model.frames[parent].parentFrame
    names = [model.frames[i].name for i in candidates if i not in above]
    return list(dict.fromkeys(names))


def _gait_order(model: pin.Model, frames: tuple[str, ...], q: np.ndarray) -> tuple[str, ...]:
    """Four feet as front-left, front-right, rear-left, rear-right (root body's frame at
    ``q``); any other number in the order found."""
    if len(frames) != 4:
        return frames
    data = model.createData()
    pin.framesForwardKinematics(model, data, q)
    root = data.oMi[1] if model.njoints > 1 else pin.SE3.Identity()
    local = [root.actInv(data.oMf[model.getFrameId(f)].translation) for f in frames]
    by_x = sorted(range(4), key=lambda k: -local[k][0])  # front pair first
    front = sorted(by_x[:2], key=lambda k: -local[k][1])  # left first
    rear = sorted(by_x[2:], key=lambda k: -local[k][1])
    return tuple(frames[k] for k in front + rear)


FOOT_SEPARATION = 1e-3
"""Two contact frames closer than this at the start are one foot counted twice [m]."""


def check_distinct_feet(robot, q: np.ndarray) -> None:
    """Refuse two contact frames at one point of ``robot`` (a :class:`~robots.robot.Robot`)
    at ``q``: a pattern that matched a foot and a frame fixed on it. The QP's contact rows
    would repeat and its systems turn singular on every tick."""
    kin = robot.kinematics(q, robot.zero_v)
    points = [kin.position(f) for f in robot.contact_frames]
    for i, j in itertools.combinations(range(len(points)), 2):
        if np.linalg.norm(points[i] - points[j]) < FOOT_SEPARATION:
            raise ConfigError("robot.contact_frames", list(robot.contact_frames),
                              f"name one foot twice: {robot.contact_frames[i]!r} and "
                              f"{robot.contact_frames[j]!r} are the same point (a pattern "
                              "that matches a frame fixed on the foot? try ['auto'])")
