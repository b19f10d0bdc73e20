"""Exports of a calibration result to the formats robot stacks load, and readers for each.

Every exported file states its frames (``parent_frame``, ``child_frame``), the direction
(``parent_T_child`` maps child coordinates into the parent frame, which is also what ROS TF
and URDF mean by a transform from parent to child), the units (metres, radians) and the
quaternion order (x, y, z, w) or that it has none.

Formats (``fmt``)
    ``yaml``, ``json``  the full result (:func:`handeye.io.write_result`).
    ``ros2-static``     a shell line ``ros2 run tf2_ros static_transform_publisher --x .. --frame-id
                        P --child-frame-id C`` (the named-argument form of ROS 2 Humble and later).
    ``launch``          a ROS 2 Python launch file starting that publisher.
    ``urdf``            a ``<robot>`` with a fixed joint and ``<origin xyz rpy>``.
    ``xacro``           a xacro macro with the same joint, parent and child as parameters.
    ``matrix``          the 4x4 matrix as text, row-major.
    ``opencv``          OpenCV FileStorage YAML (``%YAML:1.0``, ``!!opencv-matrix``) with the 4x4
                        transform, ``R`` (3x3) and ``t`` (3x1), readable by ``cv2.FileStorage``.
    ``easy_handeye``    easy_handeye / MoveIt calibration YAML (:mod:`handeye.io.easy_handeye`).

URDF angles: ``rpy`` are fixed-axis roll, pitch, yaw, ``R = Rz(yaw) Ry(pitch) Rx(roll)``
(the URDF specification), which is scipy's extrinsic ``"xyz"`` Euler sequence.

The transform exported is X by default (``which="Z"`` for Z).  Frame names come from the
result's ``frame_names`` (the TF frames a bag was read with, or ``--parent-frame`` /
``--child-frame`` at calibration), else the arguments, else the role names (``gripper``,
``cam``...).  A frame the result names is never renamed by an argument: with a ``camera_frame``
section (or ``camera_frame=`` here) X is composed with the fixed camera transform and exported
as ``tool0 -> camera_link``; any other new name is refused.

Security: frame names must be ROS names (``handeye.io.frames``), and every value is also quoted
for the target language (``shlex`` for the shell script, Python literals for the launch file,
XML attribute escaping and xacro's ``$$`` for URDF/xacro, YAML double-quoted strings for
OpenCV), so that no result file can make an export run code.
"""

from __future__ import annotations

import ast
import json
import re
import shlex
from pathlib import Path

import numpy as np

from .. import se3
from ..errors import HandEyeError, InputFileError, OptionError, PoseError
from .atomic import atomic_write
from .frames import check_frame_name, frames_of, named_roles, with_camera_frame
from .results import dump

from . import FORMATS  # noqa: E402,F401  (defined in the package: listing the formats imports nothing)

_SUFFIX = {".json": "json", ".yaml": "yaml", ".yml": "yaml", ".sh": "ros2-static", ".py": "launch",
           ".urdf": "urdf", ".xacro": "xacro", ".txt": "matrix"}


def format_from_path(path) -> str:
    """The export format implied by a file name (``.launch.py`` -> launch, ``.urdf``...)."""
    name = str(path).lower()
    if name.endswith((".opencv.yml", ".opencv.yaml")):
        return "opencv"
    fmt = _SUFFIX.get(Path(name).suffix)
    if fmt is None:
        raise HandEyeError(f"{path}: cannot tell the export format from the file name; give one of "
                           f"{', '.join(FORMATS)} (e.g. fmt='opencv')")
    return fmt


rpy_from_matrix, matrix_from_rpy = se3.rpy_from_matrix, se3.matrix_from_rpy     # URDF rpy (the one converter)


def _pick(data: dict, which: str, parent: str | None, child: str | None, source: str):
    """The transform to export and its frames, after the camera-frame composition and the
    frame-name checks.  Returns ``(T, parent, child, role)``."""
    if which not in ("X", "Z"):
        raise HandEyeError(f"which must be 'X' or 'Z', got {which!r}")
    sec = data[which]
    p0, c0 = frames_of(data, which)
    check_frame_name(p0, f"{source}: {which} parent frame")
    check_frame_name(c0, f"{source}: {which} child frame")
    T = np.array(sec["matrix"], dtype=float)
    if T.shape != (4, 4) or not np.isfinite(T).all():
        raise HandEyeError(f"{source}: {which}.matrix is not a finite 4x4 matrix")
    T = se3.check_poses(T, which)
    role = sec.get("roles") or sec["name"]
    named_p, named_c = named_roles(data, which)
    cam = data.get("camera_frame") if which == "X" else None
    if cam is not None:
        check_frame_name(cam["parent_frame"], f"{source}: camera_frame.parent_frame")
        if child is None or child == cam["parent_frame"]:
            T = T @ se3.inv(se3.check_poses(np.array(cam["matrix"], dtype=float), "camera_frame"))
            c0, named_c = cam["parent_frame"], True
        elif child == c0:
            pass                                  # the optical frame itself, asked for by name
    if parent is not None:
        check_frame_name(parent, "parent frame (parent=)")
        if named_p and parent != p0:
            raise OptionError(
                f"parent frame {parent!r}: {which}'s parent frame is {p0!r} ({source}); exporting {which} under "
                f"another parent name would publish a wrong transform. Export {p0!r} and compose it with "
                f"{parent}_T_{p0} in your TF tree")
        p0 = parent
    if child is not None:
        check_frame_name(child, "child frame (child=)")
        if named_c and child != c0:
            hint = (f"give the camera frame with its fixed transform (camera_frame={child!r}, camera_T_optical="
                    f"{child}_T_{c0}) to publish {p0} -> {child}" if which == "X" else
                    f"compose it with {c0}_T_{child} in your TF tree")
            raise OptionError(
                f"child frame {child!r}: {which} maps {c0!r} into {p0!r} ({source}); exporting it as {child!r} would "
                f"only rename the frame and publish a wrong transform; {hint}")
        c0 = child
    return T, p0, c0, role


def _f(v: float) -> str:
    return repr(float(v))


def _text(s) -> str:
    """A value made safe for a one-line comment: control characters shown escaped."""
    return "".join(c if c.isprintable() else repr(c)[1:-1] for c in str(s))


def _xml(v, *, xacro: bool = False) -> str:
    """An XML attribute value, escaped (and ``$`` doubled for xacro, which evaluates ``${...}``)."""
    from xml.sax.saxutils import escape

    v = escape(str(v), {'"': "&quot;", "'": "&apos;", "\n": "&#10;", "\r": "&#13;", "\t": "&#9;"})
    return v.replace("$", "$$") if xacro else v


def _header(prefix: str, data: dict, which: str, parent: str, child: str, role: str, quat: str) -> str:
    setup = str(data.get("setup", "")).replace("_", "-")
    lines = [f"handeye calibration result: {which} = {role} ({setup}, method {data.get('method', '?')})",
             f"parent_frame: {parent}",
             f"child_frame: {child}",
             f"direction: {parent}_T_{child} maps {child} coordinates into {parent}: p_{parent} = T @ p_{child}",
             "units: translation metres, angles radians",
             f"quaternion_order: {quat}"]
    cam = data.get("camera_frame") if which == "X" else None
    if cam is not None and child == cam.get("parent_frame"):
        lines.append(f"composed: {parent}_T_{child} = X @ inv({cam.get('name', 'camera_frame')}) "
                     f"(fixed camera transform from {cam.get('source', 'given')})")
    return "".join(f"{prefix}{_text(l)}\n" for l in lines)


def _static_args(T, parent, child) -> list:
    t = T[:3, 3]
    q = se3.quat_from_matrix(T[:3, :3])
    vals = dict(zip(("--x", "--y", "--z", "--qx", "--qy", "--qz", "--qw"), [*t, *q]))
    out = []
    for k, v in vals.items():
        out += [k, _f(v)]
    return out + ["--frame-id", str(parent), "--child-frame-id", str(child)]


def _launch_node(T, parent, child) -> str:
    """One ``static_transform_publisher`` Node of a ROS 2 launch file (values quoted by repr)."""
    a = _static_args(T, parent, child)
    args = "\n                ".join(f"{a[k]!r}, {a[k + 1]!r}," for k in range(0, len(a), 2))
    name = "handeye_" + re.sub(r"[^A-Za-z0-9_]", "_", f"{parent}_to_{child}")
    return ("        Node(\n            package=\"tf2_ros\",\n            executable=\"static_transform_publisher\",\n"
            f"            name={name!r},\n            arguments=[\n                {args}\n            ],\n        ),\n")


def _launch_file(header: str, nodes) -> str:
    """A ROS 2 Python launch file publishing ``nodes`` (:func:`_launch_node`)."""
    return (header + "from launch import LaunchDescription\nfrom launch_ros.actions import Node\n\n\n"
            "def generate_launch_description():\n    return LaunchDescription([\n" + "".join(nodes) + "    ])\n")


def _xml_head(header: str) -> str:
    """The XML declaration and ``header`` as a comment (``--`` cannot stand inside one)."""
    return "<?xml version=\"1.0\"?>\n<!--\n" + re.sub("-(?=-)", "- ", header).replace("-\n", "- \n") + "-->\n"


def _origin(T) -> str:
    xyz = " ".join(_f(v) for v in T[:3, 3])
    rpy = " ".join(_f(v) for v in rpy_from_matrix(T[:3, :3]))
    return f"<origin xyz=\"{xyz}\" rpy=\"{rpy}\"/>"


def _urdf_joint(T, parent, child) -> str:
    """A fixed URDF joint ``parent -> child`` at ``T`` (names XML-escaped)."""
    return (f"  <joint name=\"{_xml(parent + '_to_' + child)}\" type=\"fixed\">\n    <parent link=\"{_xml(parent)}\"/>\n"
            f"    <child link=\"{_xml(child)}\"/>\n    {_origin(T)}\n  </joint>\n")


def _matrix_rows(T) -> str:
    return "\n".join(" ".join(f"{v: .17g}" for v in row) for row in T)


def export_text(data: dict, fmt: str, *, which: str = "X", parent: str | None = None, child: str | None = None,
                path=None, source=None, camera_frame: str | None = None, camera_T_optical=None) -> str:
    """The text of an export of the result dict ``data`` (:func:`handeye.io.read_result`).

    Frame names must be ROS names (:func:`handeye.io.frames.check_frame_name`), and every value
    is quoted for the target language anyway (shell, Python, XML, YAML).  ``parent`` / ``child``
    name frames the result leaves unnamed (the role names ``gripper``, ``cam``...); a frame the
    result names cannot be renamed (that would publish a wrong transform).  With the
    ``camera_frame`` section of ``data`` (:func:`handeye.io.frames.with_camera_frame`), or
    ``camera_frame`` and ``camera_T_optical`` given here, X is exported as
    ``parent -> camera_frame`` (``X @ inv(camera_T_optical)``).  ``source`` names where ``data``
    came from in error messages.
    """
    if fmt in ("yaml", "json"):
        return dump(data, f"x.{fmt}")
    if fmt not in FORMATS:
        raise HandEyeError(f"unknown export format {fmt!r}; use one of {', '.join(FORMATS)}")
    if (camera_frame is None) != (camera_T_optical is None):
        raise OptionError("give camera_frame and camera_T_optical together")
    if camera_frame is not None:
        data = with_camera_frame(data, camera_frame, camera_T_optical)
    source = str(source or "the result")
    T, p, c, role = _pick(data, which, parent, child, source)
    if fmt == "easy_handeye":
        return _easy_handeye(data, which, T, p, c, role)
    t, R = T[:3, 3], T[:3, :3]
    if fmt == "ros2-static":
        return ("#!/bin/sh\n" + _header("# ", data, which, p, c, role, "x, y, z, w (scalar last): --qx --qy --qz --qw")
                + "exec ros2 run tf2_ros static_transform_publisher " + shlex.join(_static_args(T, p, c)) + "\n")
    if fmt == "launch":
        return _launch_file(_header("# ", data, which, p, c, role, "x, y, z, w (scalar last): --qx --qy --qz --qw"),
                            [_launch_node(T, p, c)])
    if fmt in ("urdf", "xacro"):
        quat = "none (URDF rpy: fixed-axis roll, pitch, yaw in radians, R = Rz(yaw) Ry(pitch) Rx(roll))"
        head = _xml_head(_header("  ", data, which, p, c, role, quat))
        if fmt == "urdf":
            return (head + "<robot name=\"handeye_calibration\">\n"
                    f"  <link name=\"{_xml(p)}\"/>\n  <link name=\"{_xml(c)}\"/>\n" + _urdf_joint(T, p, c) + "</robot>\n")
        return (head + "<robot xmlns:xacro=\"http://www.ros.org/wiki/xacro\">\n"
                f"  <xacro:macro name=\"handeye_calibration\" params=\"parent:={_xml(p, xacro=True)} "
                f"child:={_xml(c, xacro=True)}\">\n"
                "    <joint name=\"${parent}_to_${child}\" type=\"fixed\">\n"
                "      <parent link=\"${parent}\"/>\n      <child link=\"${child}\"/>\n"
                f"      {_origin(T)}\n    </joint>\n  </xacro:macro>\n</robot>\n")
    if fmt == "matrix":
        return _header("# ", data, which, p, c, role, "none (4x4 homogeneous matrix, row-major)") + _matrix_rows(T) + "\n"
    # opencv

    def mat(name, M):
        M = np.atleast_2d(M)
        vals = ", ".join(_f(v) for v in M.ravel())
        return (f"{name}: !!opencv-matrix\n   rows: {M.shape[0]}\n   cols: {M.shape[1]}\n   dt: d\n"
                f"   data: [ {vals} ]\n")

    def ystr(v):
        return json.dumps(str(v))          # a YAML double-quoted scalar, every character escaped

    q = se3.quat_from_matrix(R)
    return ("%YAML:1.0\n---\n" + _header("# ", data, which, p, c, role, "x, y, z, w (scalar last) in quaternion_xyzw")
            + f"parent_frame: {ystr(p)}\nchild_frame: {ystr(c)}\n"
            + f"direction: {ystr(f'{p}_T_{c}: p_{p} = T * p_{c}')}\nunits: \"m\"\n"
            + mat("transform", T) + mat("R", R) + mat("t", t.reshape(3, 1)) + mat("quaternion_xyzw", q.reshape(1, 4)))


def _easy_handeye(data, which, T, p, c, role) -> str:
    from .easy_handeye import easy_handeye_text

    if which != "X":
        raise HandEyeError("the easy_handeye format holds the hand-eye transform X only (which='X')")
    setup = data.get("setup", "eye_in_hand")
    names = data.get("frame_names") or {}
    other = "base" if setup == "eye_in_hand" else "gripper"
    frames = {"cam": c, "gripper" if setup == "eye_in_hand" else "base": p,
              other: names.get(other, other), "target": names.get("target", "target")}
    for role_name in (other, "target"):
        check_frame_name(frames[role_name], f"the result's {role_name} frame")
    head = _header("# ", data, which, p, c, role, "x, y, z, w (scalar last): transformation qx qy qz qw")
    return easy_handeye_text(T, setup, frames, head)


def write_export(data: dict, path, fmt: str | None = None, *, which: str = "X", parent: str | None = None,
                 child: str | None = None, protect=(), source=None, camera_frame: str | None = None,
                 camera_T_optical=None) -> None:
    """Write an export atomically (the ``.sh`` export executable); ``fmt`` defaults to
    :func:`format_from_path`; the keywords are those of :func:`export_text`."""
    fmt = fmt or format_from_path(path)
    atomic_write(path, export_text(data, fmt, which=which, parent=parent, child=child, source=source,
                                   camera_frame=camera_frame, camera_T_optical=camera_T_optical),
                 protect=protect, executable=fmt == "ros2-static")


def _header_frames(text: str, path) -> tuple[str, str]:
    p = re.search(r"parent_frame:\s*\"?([^\s\"]+)", text)
    c = re.search(r"child_frame:\s*\"?([^\s\"]+)", text)
    if not (p and c):
        raise InputFileError(path, "no parent_frame/child_frame stated")
    return p.group(1), c.group(1)


def _from_static_args(args: list, path) -> np.ndarray:
    try:
        kv = {args[k]: args[k + 1] for k in range(0, len(args) - 1) if str(args[k]).startswith("--")}
        t = [float(kv[k]) for k in ("--x", "--y", "--z")]
        q = np.array([float(kv[k]) for k in ("--qx", "--qy", "--qz", "--qw")])
    except (KeyError, ValueError) as e:
        raise InputFileError(path, f"static_transform_publisher arguments incomplete: {e}") from None
    try:        # the one quaternion-row parser
        T = se3.poses_from_quat_rows([[*t, *q]], "static_transform_publisher")[0]
    except PoseError as e:
        raise InputFileError(path, f"static_transform_publisher arguments: {e.defect}") from None
    return T, kv.get("--frame-id"), kv.get("--child-frame-id")


def read_export(path, fmt: str | None = None, *, which: str = "X") -> tuple[str, str, np.ndarray]:
    """Read an exported transform back: ``(parent_frame, child_frame, parent_T_child)``."""
    path = Path(path)
    if not path.is_file():
        raise InputFileError(path, "no such file")
    fmt = fmt or format_from_path(path)
    try:
        p, c, T = _read_export(path, fmt, which)
        return p, c, se3.check_poses(np.asarray(T, dtype=float), f"{p}_T_{c}")
    except (InputFileError, OptionError):
        raise
    except HandEyeError as e:
        raise InputFileError(path, str(e)) from None
    except (ValueError, KeyError, TypeError, IndexError, StopIteration, SyntaxError, RecursionError) as e:
        raise InputFileError(path, f"not a readable {fmt} export ({type(e).__name__}: {e})") from None


def _read_export(path: Path, fmt: str, which: str):
    from .poses import read_text

    text = read_text(path)
    if fmt == "easy_handeye":
        from .easy_handeye import read_easy_handeye

        cal = read_easy_handeye(path)
        return cal.parent_frame, cal.child_frame, cal.X
    if fmt in ("yaml", "json"):
        from .results import read_result

        d = read_result(path)
        return (*frames_of(d, which), np.array(d[which]["matrix"], dtype=float))
    if fmt == "ros2-static":
        line = next((l for l in text.splitlines() if "static_transform_publisher" in l and not l.startswith("#")), None)
        if line is None:
            raise InputFileError(path, "no static_transform_publisher line")
        T, p, c = _from_static_args(shlex.split(line), path)
        return p, c, T
    if fmt == "launch":
        tree = ast.parse(text)
        for node in ast.walk(tree):
            if isinstance(node, ast.keyword) and node.arg == "arguments":
                T, p, c = _from_static_args(ast.literal_eval(node.value), path)
                return p, c, T
        raise InputFileError(path, "no Node(arguments=[...]) in the launch file")
    if fmt in ("urdf", "xacro"):
        from ._xml import parse_xml

        root = parse_xml(text, path, "an export")
        origin = next(root.iter("origin"), None)
        if origin is None:
            raise InputFileError(path, "no <origin> element")
        xyz = [float(v) for v in origin.get("xyz", "0 0 0").split()]
        rpy = [float(v) for v in origin.get("rpy", "0 0 0").split()]
        p, c = next(root.iter("parent")).get("link"), next(root.iter("child")).get("link")
        if fmt == "xacro":
            macro = next(e for e in root.iter() if e.tag.endswith("macro"))
            params = dict(kv.split(":=") for kv in macro.get("params").split())
            p, c = params["parent"], params["child"]
        return p, c, se3.make(matrix_from_rpy(rpy), xyz)
    if fmt == "matrix":
        p, c = _header_frames(text, path)
        return p, c, np.loadtxt(path, comments="#").reshape(4, 4)
    if fmt == "opencv":
        p, c = _header_frames(text, path)
        m = re.search(r"transform:\s*!!opencv-matrix.*?data:\s*\[([^\]]*)\]", text, re.S)
        if not m:
            raise InputFileError(path, "no 'transform' !!opencv-matrix")
        return p, c, np.array([float(v) for v in m.group(1).split(",")]).reshape(4, 4)
    raise HandEyeError(f"unknown export format {fmt!r}; use one of {', '.join(FORMATS)}")
