"""Frame names and the TF tree around an export.

Frame names
    Every frame name that reaches an export (from a result file, a bag, ``--parent-frame`` /
    ``--child-frame`` or a Python argument) must be a ROS name: tokens of letters, digits and
    underscores, not starting with a digit, separated by single ``/`` (one leading ``/`` is
    allowed, as tf2 strips it), no ``__`` (reserved by ROS 2), at most 255 characters.
    Anything else is refused by :func:`check_frame_name` with an error naming where the name
    came from; the exports quote every value for their target language as well.

Camera frame
    A calibration against ``camera_optical`` gives ``X = tool0_T_camera_optical``; when the
    camera driver already publishes ``camera_link -> camera_optical``, publishing X as well
    would give ``camera_optical`` two parents.  :func:`with_camera_frame` records the fixed
    ``camera_link_T_camera_optical`` in the result (section ``camera_frame``), and the exports
    of X then publish ``tool0 -> camera_link``: ``tool0_T_camera_link = X @ inv(camera_link_T_camera_optical)``
    (eye-to-hand: ``base_T_camera_link``).  The fixed transform comes from a bag's
    ``/tf_static`` (:func:`read_tf_tree`, :meth:`TFTree.static_transform`) or is given.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .. import se3
from ..errors import HandEyeError, InputFileError, OptionError

_TOKEN = r"[A-Za-z_][A-Za-z0-9_]*"
_NAME = re.compile(rf"/?{_TOKEN}(?:/{_TOKEN})*")
MAX_NAME = 255

#: Role names of the frames of X and Z per setup (``handeye.result.FRAMES``).
ROLES = ("base", "gripper", "cam", "target")


def frame_name_problem(name) -> str | None:
    """Why ``name`` is not a ROS frame name, or None if it is one."""
    if not isinstance(name, str):
        return f"expected a string, got {type(name).__name__}"
    if not name:
        return "empty"
    if len(name) > MAX_NAME:
        return f"{len(name)} characters (at most {MAX_NAME})"
    if not _NAME.fullmatch(name):
        bad = sorted({c for c in name if not (c.isascii() and (c.isalnum() or c in "_/"))})
        if bad:
            return "contains " + ", ".join(repr(c) for c in bad[:5]) + \
                ": only letters, digits, '_' and '/' between names are allowed"
        parts = (name[1:] if name.startswith("/") else name).split("/")
        if any(not t for t in parts):
            return "empty part between '/' (a trailing '/' or '//')"
        return "a name (or a part between '/') starts with a digit"
    if "__" in name:
        return "contains '__' (reserved in ROS 2 names)"
    return None


def check_frame_name(name, where: str) -> str:
    """Return ``name`` if it is a ROS frame name, else raise :class:`~handeye.errors.OptionError`
    naming ``where`` it came from (``"--parent-frame"``, ``"result.yaml: frame_names.cam"``...)."""
    why = frame_name_problem(name)
    if why is not None:
        shown = repr(name) if len(repr(name)) <= 80 else repr(name)[:77] + "..."
        raise OptionError(f"{where}: {shown} is not a valid ROS frame name ({why})")
    return name


# ---- the TF tree of a bag ------------------------------------------------------------------------

@dataclass
class TFTree:
    """The TF edges of a bag: ``edges[(parent, child)]`` is the last ``parent_T_child`` seen;
    ``static`` holds the edges published on ``/tf_static``."""

    source: str
    edges: dict = field(default_factory=dict)
    static: set = field(default_factory=set)

    def parents(self, child: str) -> list:
        """The frames that publish ``child`` (a valid tree has at most one)."""
        return sorted({p for p, c in self.edges if c == child.lstrip("/")})

    def static_transform(self, parent: str, child: str) -> np.ndarray:
        """``parent_T_child`` through a chain of ``/tf_static`` edges (walked up or down)."""
        from .bags import _chain

        parent, child = parent.lstrip("/"), child.lstrip("/")
        static_edges = {e: None for e in self.static}
        if not static_edges:
            raise InputFileError(self.source, f"no /tf_static transforms: cannot look up {parent} -> {child}; "
                                              "give the transform (camera_T_optical=x,y,z,qx,qy,qz,qw)")
        try:
            chain = _chain(static_edges, parent, child, Path(self.source))
        except InputFileError as e:
            raise InputFileError(self.source, f"{parent} -> {child} is not fixed in /tf_static: "
                                              f"{str(e).split(': ', 1)[-1]}") from None
        T = np.eye(4)
        for edge, inverted in chain:
            T = T @ (se3.inv(self.edges[edge]) if inverted else self.edges[edge])
        return T


def read_tf_tree(path) -> TFTree:
    """The TF edges (``/tf`` and ``/tf_static``) of a ROS 1 or ROS 2 bag."""
    from .bags import TF_TOPICS, _open, _pose7, _to_T

    path = Path(path)
    reader = _open(path)
    try:
        reader.open()
    except Exception as e:  # rosbags raises its own error types for unreadable bags
        raise InputFileError(path, f"cannot open bag: {e}") from None
    last, static = {}, set()
    try:
        conns = [c for c in reader.connections if c.topic in TF_TOPICS]
        for conn, _, raw in reader.messages(connections=conns):
            msg = reader.deserialize(raw, conn.msgtype)
            for tr in msg.transforms:
                e = (tr.header.frame_id.lstrip("/"), tr.child_frame_id.lstrip("/"))
                last[e] = _pose7(tr)
                if conn.topic == "/tf_static":
                    static.add(e)
    except InputFileError:
        raise
    except Exception as e:
        raise InputFileError(path, f"cannot read the TF messages: {type(e).__name__}: {e}") from None
    finally:
        reader.close()
    edges = {e: _to_T([row], path, f"TF transform {e[0]} -> {e[1]}")[0] for e, row in last.items()}
    return TFTree(str(path), edges, static)


# ---- the camera frame of the exports ------------------------------------------------------------

def camera_frame_role(setup: str) -> tuple[str, str]:
    """(parent role, child role) of X: the camera is X's child in both setups."""
    return ("gripper", "cam") if setup == "eye_in_hand" else ("base", "cam")


def with_camera_frame(data: dict, camera_frame: str, camera_T_optical, *, source: str = "given") -> dict:
    """The result dict ``data`` with X's exports re-parented onto ``camera_frame``.

    ``camera_T_optical`` is the fixed ``camera_frame_T_<X's child>`` (e.g. ``camera_link_T_camera_optical``
    published by the camera driver); the exports of X then publish ``<X's parent> -> camera_frame``
    with ``X @ inv(camera_T_optical)``, so that the driver's own transform stays the only parent
    of the optical frame.  X itself (and Z, the residuals, the samples) are unchanged: the result
    still describes the frame the sensor measured in.

    ``camera_frame`` naming the measured frame itself (X's child) asks for X as it is: ``data``
    is returned unchanged, and ``camera_T_optical`` must then be the identity or ``None`` (anything
    else is refused: a frame is at the identity from itself).  A ``camera_frame`` that is already another
    frame of the result (X's parent, Z's frames, a frame named in ``frame_names``) is refused: the
    export would make that frame its own parent (``tool0 -> tool0``) or give it a second parent.
    """
    check_frame_name(camera_frame, "camera frame")
    if camera_T_optical is None and camera_frame == data["X"]["child_frame"]:
        camera_T_optical = np.eye(4)
    T = se3.check_poses(np.asarray(camera_T_optical, dtype=float), f"{camera_frame}_T_optical")
    if T.shape != (4, 4):
        raise OptionError(f"the camera transform must be one 4x4 pose, got shape {T.shape}")
    from ..result import describe_pose

    optical = data["X"]["child_frame"]
    if camera_frame == optical:
        if not np.allclose(T, np.eye(4), rtol=0.0, atol=1e-9):
            raise OptionError(f"camera_frame={camera_frame} is the measured frame (X's child) itself, so "
                              f"{camera_frame}_T_{optical} is the identity, but the camera transform given is not; "
                              "name the frame the transform leads to (e.g. camera_link)")
        return data
    taken = {data["X"]["parent_frame"]: "X's parent frame", data["Z"]["parent_frame"]: "Z's parent frame",
             data["Z"]["child_frame"]: "Z's child frame"}
    for role, frame in (data.get("frame_names") or {}).items():
        taken.setdefault(frame, f"the frame of role {role!r}")
    taken.pop(optical, None)
    if camera_frame in taken:
        raise OptionError(f"camera_frame={camera_frame} is {taken[camera_frame]} already: X would be exported as "
                          f"{data['X']['parent_frame']} -> {camera_frame}, a frame as its own parent or with a second "
                          "parent (an invalid URDF, a loop in TF); name the camera's own frame (e.g. camera_link)")
    out = dict(data)
    out["camera_frame"] = {"name": f"{camera_frame}_T_{optical}", "parent_frame": camera_frame, "child_frame": optical,
                           "source": str(source), **describe_pose(T)}
    return out


def parse_numbers(text, what: str, counts=(1,), *, label: str = "") -> list:
    """Comma-separated finite numbers from a text (a command-line value, a pose given as text).

    The one parser of such lists: a non-number or non-finite value is named with its position,
    a count not in ``counts`` says what was expected (``label`` spells the values, e.g.
    ``"x,y,z,qx,qy,qz,qw"``); errors are :class:`~handeye.errors.OptionError` naming ``what``.
    """
    import math

    vals = []
    for k, v in enumerate(t for t in str(text).split(",") if t.strip() != ""):
        try:
            f = float(v)
        except ValueError:
            raise OptionError(f"{what}: {v.strip()!r} (value {k + 1} of {text!r}) is not a number") from None
        if not math.isfinite(f):
            raise OptionError(f"{what}: {v.strip()!r} (value {k + 1} of {text!r}) is not a finite number")
        vals.append(f)
    if len(vals) not in counts:
        spelled = f" {label}" if label else ""
        raise OptionError(f"{what}: expected {' or '.join(str(c) for c in counts)} numbers{spelled}, got {len(vals)} "
                          f"({text!r})")
    return vals


def parse_pose7(text: str, what: str) -> np.ndarray:
    """``x,y,z,qx,qy,qz,qw`` (metres, quaternion scalar last) -> 4x4; errors name ``what``.

    The one parser of a pose given as text (``--X``, ``--Z``, ``--camera-transform``): every
    value is checked where it is read (:func:`parse_numbers`), the quaternion by the one
    quaternion check (:func:`handeye.se3.check_quat`, via :func:`handeye.se3.poses_from_quat_rows`)
    and the pose by :func:`handeye.se3.check_poses`.
    """
    from ..errors import PoseError

    vals = parse_numbers(text, what, (7,), label="x,y,z,qx,qy,qz,qw")
    try:        # the one quaternion-row parser and pose validator
        return se3.check_poses(se3.poses_from_quat_rows([vals], what), what)[0]
    except PoseError as e:
        raise OptionError(f"{what} {text}: {e.defect}") from None


def frames_of(data: dict, which: str) -> tuple[str, str]:
    """(parent, child) frame names of ``which`` in a result dict (real names when known)."""
    if which not in ("X", "Z"):
        raise HandEyeError(f"which must be 'X' or 'Z', got {which!r}")
    sec = data[which]
    names = data.get("frame_names") or {}
    from ..result import FRAMES

    roles = FRAMES.get(data.get("setup"), {}).get(which)
    if roles:
        return names.get(roles[0], sec["parent_frame"]), names.get(roles[1], sec["child_frame"])
    return sec["parent_frame"], sec["child_frame"]


def named_roles(data: dict, which: str) -> tuple[bool, bool]:
    """Whether ``which``'s parent and child have real names (not only role names) in ``data``."""
    from ..result import FRAMES

    names = data.get("frame_names") or {}
    roles = FRAMES.get(data.get("setup"), {}).get(which, ("", ""))
    return roles[0] in names, roles[1] in names
