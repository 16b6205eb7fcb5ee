"""The 3D view: the arm, its set-point, compliance, obstacles, surfaces and forces, in a browser.

:class:`View` watches the servo loop and draws, with Meshcat (three.js in the browser):

- the arm from its model: an arm loaded from a URDF file (:func:`cosmos.robot.load`) with its
  own meshes, each geometry of the file's visual model (Pinocchio's, reduced as the arm's
  model is) sent once as Meshcat's ``DaeMeshGeometry``, ``StlMeshGeometry`` or
  ``ObjMeshGeometry`` of the mesh file (or a ``Box``, ``Sphere`` or ``Cylinder``) and placed
  at every frame where Pinocchio's ``updateGeometryPlacements`` puts it; the PUMA (or an arm
  whose meshes cannot be loaded) as each link's capsule (``robot.spec.capsules``), a
  cylinder with a sphere at each joint, placed from the model's frames; a triad at the tool
  point;
- the tool point's set-point (a small green sphere; hidden during joint moves);
- the active compliance constraint, translucent: a line, a plane, a circle or a sphere;
- the obstacles, translucent red, each with a shell for its margin, following their SHIFTs;
- the contact surfaces, solid (opaque, sand-coloured): a plane as a slab 1.2 m square and
  5 mm thick whose top face is on the plane, a box, a sphere;
- a PUSH as a magenta arrow whose head touches the tool point, 2 cm per newton, and the
  contact force (what the surfaces exert on the tool) as an amber arrow from the tool point
  along the force, 1 cm per newton; each is hidden while its force is 0.

It streams to a live page (``serve``), records the run as an animation in one static HTML file
(``record``), or both, and costs the servo little: :meth:`View.on_tick` only counts, except
every ``rate // fps`` ticks (so at least ``fps`` frames per simulated second; 30 by default),
where compiled kernels place every part at once and encode their Meshcat ``set_transform``
commands, which go to the server in one non-blocking write. Objects are created once
(``set_object``), then only moved; an obstacle, a surface or a constraint is sent again only
when it appears, moves or goes. Pacing in real time is the caller's (``cosmos run --view``
adds the :class:`~cosmos.observers.progress.RealTimePacer`).

What Meshcat does is Meshcat's: every object is made of :mod:`meshcat.geometry` (``Box``,
``Sphere``, ``Cylinder`` -- a cone is one with ``radiusTop=0`` --, a ``TriangularMeshGeometry``
for the compliance circle's torus, which Meshcat lacks, ``LineSegments`` of a
``PointsGeometry`` for the floor, ``triad``, ``Mesh`` in a ``MeshPhongMaterial``), every
command is one of :mod:`meshcat.commands` (``SetObject``, ``SetTransform``, ``SetProperty``,
``Delete``, ``SetAnimation``) packed as Meshcat's ``Visualizer`` packs it,
``umsgpack.packb(command.lower())``, and a recording is a :mod:`meshcat.animation`
``Animation``. Meshcat is loaded (about a second) only when a view is made, while its server
starts. Three things are ours, for a reason:

- The per-frame encoding of poses (the arm's parts, a moving obstacle). A compiled kernel
  writes the bytes of Meshcat's packed ``SetTransform(matrix, path)`` (the part that depends
  on the path is packed once, from Meshcat's own command; a test holds the two byte for
  byte), because ``lower()`` and ``packb`` per command take 1.2-3 ms for a frame's 16 poses
  against 8 us (150-400 times as long: 36-90 us per servo tick at 30 frames per second,
  about the tick itself).
- The animation's tracks, filled from the key frames that the recording picks (where a value
  changes) and converted in one vectorised call, rather than by Meshcat's
  ``at_frame(...).set_transform``, which inserts one frame at a time and drops the scale that
  the links' unit cylinders need.
- The server. It is a subprocess (``python -m cosmos.observers.view``), so that serving pages
  and web sockets never runs on the servo's interpreter: Meshcat's viewer (its
  ``main.min.js``) behind a small tornado application of our own, because of what
  ``meshcat/servers/zmqserver.py`` (0.3.2) does: its ``ZMQWebSocketBridge`` calls
  ``app.listen(port)`` with no address, so its web server listens on every interface (0.0.0.0
  and ::) whatever ``host`` says (``host`` only goes into the printed URL), and its ZeroMQ
  protocol is a REQ/REP round trip per command. Ours listens on ``host`` only (127.0.0.1 by
  default), and nowhere else: the view writes its batches into the server's standard input
  (a non-blocking pipe), which the server reads every 12 ms, so the servo never waits for it
  and wakes nobody. The server keeps the scene (for pages that open later) and passes on to
  the browsers, at most every 12 ms, the poses that changed. It exits when its standard input
  closes, so it cannot outlive the program that started it.

A recording keeps the frames at ``record_fps`` (30) per simulated second, key frames only
where a value changes, in float32, and writes them as one Meshcat animation with Meshcat's
viewer inlined: the file replays in a browser from disk, with no server (about 1 MB, most of
it the viewer's script, plus some 40 kB per simulated second).

The simulator's surfaces and contact force are read in :meth:`View._frame` from the arm
(``loop.arm.surface_shapes``: name -> an obstacle-style row of :mod:`cosmos.control.shapes`;
``loop.arm.contact_force``: (3,) [N], base frame); an arm without them draws none.
"""

from __future__ import annotations

import atexit
import base64
import fcntl
import functools
import importlib.util
import math
import os
import select
import struct
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from cosmos.control import shapes as S
from cosmos.errors import CosmosError

if TYPE_CHECKING:
    from cosmos.robot import Robot
    from cosmos.servo import ServoLoop

#: The length of a PUSH arrow per newton of force [m/N].
FORCE_SCALE = 0.02
#: The length of the contact force's arrow per newton [m/N] (contact forces run to 50 N).
CONTACT_SCALE = 0.01
_ARROW_HEAD = 0.045  # the length of an arrow's head [m]
#: A plane surface is drawn as a square slab this wide [m] and thick [m], its top on the plane.
SURFACE_SIDE, SURFACE_THICKNESS = 1.2, 0.005
#: Frames per simulated second of a recording.
RECORD_FPS = 30.0
#: How long the server may take to start [s].
START_TIMEOUT = 10.0
#: The first web port tried when none is asked for; the next 99 are tried after it.
DEFAULT_PORT = 7000

_TOLERANCE = 1e-5  # a transform changed if an entry moved by more than this [m or -]
_ROOT = "/meshcat"
_ARM, _JOINT, _BASE = 0xD9D6CC, 0xA9ADB3, 0x6E747C
_OBSTACLE, _SETPOINT, _FORCE, _CONSTRAINT = 0xD9534F, 0x2ECC40, 0xFF2E97, 0x1E90FF
_SURFACE, _CONTACT = 0xB8A47E, 0xFF9F1C  # a sand-coloured solid; an amber arrow

_SET_OBJECT, _SET_TRANSFORM, _SET_PROPERTY, _DELETE = b"o", b"t", b"p", b"d"
#: The kind of a record in a batch, by the Meshcat command's type.
_KINDS = {"set_object": _SET_OBJECT, "set_transform": _SET_TRANSFORM,
          "set_property": _SET_PROPERTY, "delete": _DELETE, "set_animation": b"a"}
_POSES = b"A"  # a batch's record of all the arm's poses: set_transform records end to end

Command = tuple[bytes, str, bytes]  # (kind, path, msgpack data of the Meshcat command)


class ViewError(CosmosError):
    """The 3D view cannot start (its port is taken, its address is not this machine's...)."""


def exposure_warning(host: str, url: str, *, starts_run: bool) -> str | None:
    """The warning for a view that listens beyond this machine; None for a loopback address.

    Args:
        host: the address the view listens on (``--host``); a name counts as loopback only
            if every address it resolves to is.
        url: the page's address (its port is named).
        starts_run: whether opening the page starts the run (``cosmos run --view``).
    """
    import ipaddress
    import socket
    from urllib.parse import urlsplit

    try:
        addresses = {info[4][0] for info in socket.getaddrinfo(host, None)} if host else set()
    except (OSError, UnicodeError):
        addresses = set()
    if addresses and all(ipaddress.ip_address(str(a).split("%")[0]).is_loopback
                         for a in addresses):
        return None
    try:
        port = f" port {urlsplit(url).port}"
    except ValueError:
        port = ""
    every = host in ("", "0.0.0.0", "::")
    where = f"{host or '*'}{port}" + (" (every network interface)" if every else "")
    can = "watch the arm and, by opening the page, start the run" if starts_run \
        else "watch the arm"
    return (f"cosmos: warning: the view listens on {where}: anyone who can reach this machine "
            f"there can {can}; --host 127.0.0.1 keeps it to this machine")


# -- Meshcat commands, packed -----------------------------------------------------------------


def _at(path: str) -> Any:
    """Meshcat's path object for ``path`` (``/meshcat/arm/hand``)."""
    from meshcat.path import Path as MeshcatPath

    return MeshcatPath().append(path)


def _command(command: Any) -> Command:
    """A Meshcat command (:mod:`meshcat.commands`), packed, with its kind and path.

    It is packed as Meshcat's ``Visualizer`` sends it: ``umsgpack.packb(command.lower())``.
    """
    return _pack(command.lower())


def _pack(data: dict, precision: str = "double") -> Command:
    """A lowered Meshcat command, packed.

    Args:
        data: the command's ``lower()``.
        precision: of its floats, ``double`` (Meshcat's) or ``single`` (half a recording's
            animation).
    """
    import umsgpack

    packed = umsgpack.packb(data, force_float_precision=precision)
    return _KINDS[data["type"]], data["path"], bytes(packed)


def _placed(path: str, obj: Any, matrix: np.ndarray) -> list[Command]:
    """The commands that create ``obj`` (a Meshcat object) at ``path``, placed at ``matrix``."""
    from meshcat.commands import SetObject, SetTransform

    return [_command(SetObject(obj, path=_at(path))), _command(SetTransform(matrix, _at(path)))]


def _solid(geometry: Any, color: int, opacity: float = 1.0) -> Any:
    """A Meshcat mesh of ``geometry`` in a Phong material.

    A translucent one (``opacity`` < 1) writes no depth, so that what is behind it still shows.
    """
    from meshcat.geometry import Mesh, MeshPhongMaterial

    return Mesh(geometry, MeshPhongMaterial(color=color, opacity=opacity,
                                            depthWrite=opacity == 1.0))


def _record(command: Command) -> bytes:
    """One command in the framing of a batch: kind, path length, path, data length, data."""
    kind, path, data = command
    encoded = path.encode()
    return kind + struct.pack(">H", len(encoded)) + encoded + struct.pack(">I", len(data)) + data


def _records(blob: bytes) -> list[Command]:
    """The commands of a batch (the inverse of :func:`_record`, for the server)."""
    commands, at, view = [], 0, memoryview(blob)
    while at < len(blob):
        kind = bytes(view[at:at + 1])
        (size,) = struct.unpack_from(">H", blob, at + 1)
        path = bytes(view[at + 3:at + 3 + size]).decode()
        at += 3 + size
        (length,) = struct.unpack_from(">I", blob, at)
        commands.append((kind, path, bytes(view[at + 4:at + 4 + length])))
        at += 4 + length
    return commands


#: The tail of a packed ``SetTransform``: its matrix's 16 values, each a msgpack float64 (the
#: 0xcb tag, then 8 big-endian bytes), column by column.
_MATRIX_BYTES = 16 * 9


def _transform_heads(paths: list[str]) -> tuple[np.ndarray, np.ndarray]:
    """The constant part of each path's ``set_transform`` record, before the matrix's values.

    A record is the batch framing, then Meshcat's packed ``SetTransform(matrix, path)``; all of
    it but the matrix's values depends on the path only, so it is packed once here (from
    Meshcat's own command, with the identity), and the compiled ``encode`` writes the values
    after it at every frame. Returns the heads end to end, and where each starts (one more
    entry: the end).
    """
    from meshcat.commands import SetTransform

    heads = []
    for path in paths:
        kind, _, data = _command(SetTransform(np.eye(4), _at(path)))
        if data[-_MATRIX_BYTES::9] != b"\xcb" * 16:  # not float64 values: a new umsgpack
            raise ViewError("umsgpack no longer packs Meshcat's matrices as float64")
        encoded = path.encode()
        heads.append(kind + struct.pack(">H", len(encoded)) + encoded
                     + struct.pack(">I", len(data)) + data[:-_MATRIX_BYTES])
    offsets = np.cumsum([0] + [len(h) for h in heads])
    return np.frombuffer(b"".join(heads), dtype=np.uint8).copy(), offsets


@functools.cache
def _kernels() -> Any:
    """The compiled parts of a frame (compiled on first use, so the server needs no numba)."""
    from cosmos._compiled import numba

    @numba.njit(cache=True, nogil=True)
    def arm(points, start, end, joints, tool_rotation, tool_position, target, matrices):
        """Every part's pose (K, 4, 4): links, joints, the tool's triad, the set-point.

        A link is a unit cylinder along y, turned onto its segment (the Rodrigues rotation
        taking e_y onto the unit segment y, with y_1 >= 0: a cylinder is the same both ways)
        and stretched to its length.
        """
        n = start.size
        for i in range(n):
            a, b = points[start[i]], points[end[i]]
            d0, d1, d2 = b[0] - a[0], b[1] - a[1], b[2] - a[2]
            length = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
            y0, y1, y2 = 0.0, 0.0, 1.0
            if length > 1e-9:
                y0, y1, y2 = d0 / length, d1 / length, d2 / length
            if y1 < 0.0:
                y0, y1, y2 = -y0, -y1, -y2
            k = 1.0 / (1.0 + y1)
            s = max(length, 1e-4)
            m = matrices[i]
            m[0, 0], m[1, 0], m[2, 0] = 1.0 - k * y0 * y0, -y0, -k * y0 * y2
            m[0, 1], m[1, 1], m[2, 1] = y0 * s, y1 * s, y2 * s
            m[0, 2], m[1, 2], m[2, 2] = -k * y0 * y2, -y2, 1.0 - k * y2 * y2
            for r in range(3):
                m[r, 3] = 0.5 * (a[r] + b[r])
        for j in range(joints.size):
            p = points[joints[j]]
            for r in range(3):
                matrices[n + j, r, 3] = p[r]
        triad = n + joints.size
        for r in range(3):
            for c in range(3):
                matrices[triad, r, c] = tool_rotation[r, c]
            matrices[triad, r, 3] = tool_position[r]
            matrices[triad + 1, r, 3] = target[r]

    @numba.njit(cache=True, nogil=True)
    def arrow(force, point, scale, head, from_point, matrices, shaft_slot, head_slot):
        """An arrow's two parts, along ``force`` and ``scale`` [m/N] long.

        Its head's apex is on ``point`` (a PUSH, pressing on the tool), or with
        ``from_point`` its tail is (the contact force: the surface pushing the tool away).
        """
        magnitude = math.sqrt(force[0] ** 2 + force[1] ** 2 + force[2] ** 2)
        u0, u1, u2 = force[0] / magnitude, force[1] / magnitude, force[2] / magnitude
        reach = magnitude * scale if from_point else 0.0
        tip = (point[0] + u0 * reach, point[1] + u1 * reach, point[2] + u2 * reach)
        h0, h2 = (0.0, 1.0) if abs(u2) < 0.9 else (1.0, 0.0)  # a helper not along u
        a0, a1, a2 = -h2 * u1, h2 * u0 - h0 * u2, h0 * u1  # (h0, 0, h2) x u
        norm = math.sqrt(a0 * a0 + a1 * a1 + a2 * a2)
        a0, a1, a2 = a0 / norm, a1 / norm, a2 / norm
        b0, b1, b2 = u1 * a2 - u2 * a1, u2 * a0 - u0 * a2, u0 * a1 - u1 * a0  # u x a
        shaft = max(magnitude * scale - head, 1e-3)
        for slot, length, back in ((head_slot, 1.0, 0.5 * head),
                                   (shaft_slot, shaft, head + 0.5 * shaft)):
            m = matrices[slot]
            m[0, 0], m[1, 0], m[2, 0] = b0, b1, b2
            m[0, 1], m[1, 1], m[2, 1] = u0 * length, u1 * length, u2 * length
            m[0, 2], m[1, 2], m[2, 2] = a0, a1, a2
            m[0, 3], m[1, 3], m[2, 3] = tip[0] - u0 * back, tip[1] - u1 * back, tip[2] - u2 * back

    @numba.njit(cache=True, nogil=True)
    def encode(matrices, heads, offsets, little, out):
        """Write every pose's ``set_transform`` record into ``out``; returns the length."""
        scratch = np.empty(1, np.float64)
        raw = scratch.view(np.uint8)
        size = 0
        for k in range(matrices.shape[0]):
            m = matrices[k]
            for i in range(offsets[k], offsets[k + 1]):
                out[size] = heads[i]
                size += 1
            for c in range(4):
                for r in range(4):
                    scratch[0] = m[r, c]
                    out[size] = 0xCB
                    for i in range(8):
                        out[size + 1 + i] = raw[7 - i] if little else raw[i]
                    size += 9
        return size

    @numba.njit(cache=True, nogil=True)
    def same(a, b):
        """Whether two 2-D arrays are equal, shape and values."""
        if a.shape[0] != b.shape[0] or a.shape[1] != b.shape[1]:
            return False
        for i in range(a.shape[0]):
            for j in range(a.shape[1]):
                if a[i, j] != b[i, j]:
                    return False
        return True

    @numba.njit(cache=True, nogil=True)
    def moved(rows, old, where, out):
        """The rows that moved: differ from ``old`` only in the columns ``where`` marks.

        Their indices go into ``out``; returns their count, or -1 if a row differs in another
        column (a new shape).
        """
        count = 0
        for i in range(rows.shape[0]):
            differs = False
            for j in range(rows.shape[1]):
                if rows[i, j] != old[i, j]:
                    if not where[j]:
                        return -1
                    differs = True
            if differs:
                out[count] = i
                count += 1
        return count

    return arm, arrow, encode, same, moved


# -- geometry ---------------------------------------------------------------------------------


def _basis(direction: np.ndarray, column: int) -> np.ndarray:
    """A rotation (3, 3) whose column ``column`` is the unit vector ``direction``."""
    x, y, z = (float(v) for v in direction)
    norm = math.sqrt(x * x + y * y + z * z)
    x, y, z = x / norm, y / norm, z / norm
    hx, hz = (0.0, 1.0) if abs(z) < 0.9 else (1.0, 0.0)  # a helper not along the axis
    ax, ay, az = -hz * y, hz * x - hx * z, hx * y  # (hx, 0, hz) x axis
    norm = math.sqrt(ax * ax + ay * ay + az * az)
    ax, ay, az = ax / norm, ay / norm, az / norm
    rotation = np.empty((3, 3))
    rotation[:, column] = x, y, z
    rotation[:, (column + 1) % 3] = ax, ay, az
    rotation[:, (column + 2) % 3] = y * az - z * ay, z * ax - x * az, x * ay - y * ax
    return rotation


def _pose(rotation: np.ndarray | None = None, position: Any = (0.0, 0.0, 0.0)) -> np.ndarray:
    matrix = np.eye(4)
    if rotation is not None:
        matrix[:3, :3] = rotation
    matrix[:3, 3] = position
    return matrix


def _ring(radius: float, tube: float, segments: int = 96, sides: int = 10) -> Any:
    """A torus in the x-y plane, centred, as Meshcat's triangle mesh (it has no torus)."""
    from meshcat.geometry import TriangularMeshGeometry

    u = np.linspace(0.0, 2 * np.pi, segments, endpoint=False)[:, None]
    v = np.linspace(0.0, 2 * np.pi, sides, endpoint=False)[None, :]
    r = radius + tube * np.cos(v)
    points = np.stack([r * np.cos(u), r * np.sin(u), tube * np.sin(v) + 0 * u], axis=-1)
    i = np.arange(segments)[:, None]
    j = np.arange(sides)[None, :]
    a, b = i * sides + j, ((i + 1) % segments) * sides + j
    c, d = ((i + 1) % segments) * sides + (j + 1) % sides, i * sides + (j + 1) % sides
    faces = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3),
                            np.stack([a, c, d], -1).reshape(-1, 3)])
    return TriangularMeshGeometry(points.reshape(-1, 3), faces)


def _floor(half: float = 1.2, step: float = 0.2) -> Any:
    """A grid of grey lines on the floor, ``half`` [m] each way from the base, every ``step``."""
    from meshcat.geometry import LineBasicMaterial, LineSegments, PointsGeometry

    ticks = np.arange(-half, half + step / 2, step)
    ends = np.array([[-half, half]] * len(ticks))
    along_x = np.stack([ends, np.stack([ticks, ticks], 1)], -1).reshape(-1, 2)
    points = np.vstack([along_x, along_x[:, ::-1]])
    points = np.hstack([points, np.zeros((len(points), 1))])
    return LineSegments(PointsGeometry(points.T, color=np.full_like(points.T, 0.35)),
                        LineBasicMaterial(vertexColors=True))


def _visual_meshes(robot: Robot) -> tuple[Any, list[tuple[str, Any, np.ndarray]]] | None:
    """An arm's visual geometry, and each of its objects' path, Meshcat object and scale.

    (The scale is a 4 x 4 matrix that the object's placement is multiplied by.)

    None for an arm with no URDF (the PUMA), or whose visual meshes cannot be loaded, or that
    has none: it is drawn by its capsules. The meshes are the files' bytes, as Meshcat's
    ``*MeshGeometry.from_file`` reads them; their colour is the URDF's material (the objects'
    ``meshColor``), a Phong material.
    """
    from meshcat.geometry import (
        Box,
        Cylinder,
        DaeMeshGeometry,
        ObjMeshGeometry,
        Sphere,
        StlMeshGeometry,
    )

    from cosmos.robot.urdf import UrdfArm, visual_geometry

    if not isinstance(robot.spec, UrdfArm):
        return None
    geom = visual_geometry(robot.spec)
    if geom is None or geom.ngeoms == 0:
        return None
    readers = {".dae": DaeMeshGeometry.from_file, ".stl": StlMeshGeometry.from_file,
               ".obj": ObjMeshGeometry.from_file}
    along_z = np.eye(4)  # Meshcat's cylinder is along y, Pinocchio's (the URDF's) along z
    along_z[:3, :3] = [[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]]
    parts: list[tuple[str, Any, np.ndarray]] = []
    for obj in geom.geometryObjects:
        shape, scale = obj.geometry, np.diag([*obj.meshScale, 1.0])
        kind = type(shape).__name__
        suffix = Path(obj.meshPath).suffix.lower()
        if suffix in readers:
            try:
                drawn = readers[suffix](obj.meshPath)
            except (OSError, UnicodeDecodeError):
                return None
        elif kind == "Box":
            drawn, scale = Box(list(2.0 * shape.halfSide)), np.eye(4)
        elif kind == "Sphere":
            drawn, scale = Sphere(shape.radius), np.eye(4)
        elif kind == "Cylinder":
            drawn, scale = Cylinder(2.0 * shape.halfLength, shape.radius), along_z
        else:  # (a capsule, a cone...: not drawn)
            continue
        red, green, blue, alpha = (float(c) for c in obj.meshColor)
        color = (int(red * 255) << 16) | (int(green * 255) << 8) | int(blue * 255)
        parts.append((f"{_ROOT}/arm/{obj.name}", _solid(drawn, color, min(alpha, 1.0)), scale))
    return geom, parts


@functools.cache
def _mesh_kernel() -> Any:
    """The compiled placement of the meshes: each object's placement times its scale."""
    from cosmos._compiled import numba

    @numba.njit(cache=True, nogil=True)
    def meshes(rotations, positions, scales, first, matrices):
        """matrices[first + i] = [R_i p_i; 0 1] @ scales[i], from Pinocchio's oMg views."""
        for i in range(len(rotations)):
            R, p, S, m = rotations[i], positions[i], scales[i], matrices[first + i]
            for r in range(3):
                for c in range(4):
                    m[r, c] = R[r, 0] * S[0, c] + R[r, 1] * S[1, c] + R[r, 2] * S[2, c] \
                        + p[r] * S[3, c]
    return meshes


class _Item:
    """A drawn thing that comes and goes: an obstacle, a surface or a compliance constraint.

    Attributes:
        path: its Meshcat path (a group; the shapes are its children).
        commands: what creates it (the children's objects and their fixed placements).
        matrix: the group's pose in the base frame (4, 4).
        moves: how many times it was moved (the channels compare it with what they sent).
    """

    def __init__(self, path: str, commands: list[Command], matrix: np.ndarray) -> None:
        self.path = path
        self.commands = commands
        self.matrix = matrix
        self.moves = 0
        self._encoding: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None

    def move(self, matrix: np.ndarray) -> None:
        """Put it at ``matrix`` (4, 4)."""
        self.matrix = matrix
        self.moves += 1

    def shift(self, row: np.ndarray) -> None:
        """Follow its obstacle row's new origin (the same shape, moved)."""
        self.move(_obstacle_matrix(row))

    def record(self) -> bytes:
        """Its pose as a ``set_transform`` record of a batch, encoded as the arm's poses are.

        (A moving obstacle is sent at every frame: Meshcat's ``lower()`` and ``packb`` took
        0.35 ms a move.)
        """
        if self._encoding is None:
            heads, offsets = _transform_heads([self.path])
            self._encoding = heads, offsets, np.empty(heads.size + _MATRIX_BYTES, np.uint8)
        heads, offsets, out = self._encoding
        size = _kernels()[2](self.matrix[None], heads, offsets, sys.byteorder == "little", out)
        return out[:size].tobytes()


#: The columns of an obstacle row that say where it is and how it moves, not what it is.
_WHERE = np.zeros(S.ROW, dtype=bool)
for _part in (S.ORIGIN, S.SHIFT_FROM, S.SHIFT_TO, slice(S.SHIFT_START, S.SHIFT_TIME + 1)):
    _WHERE[_part] = True


def _obstacle_matrix(row: np.ndarray) -> np.ndarray:
    """The pose of an obstacle's group: its origin, and its axis as the shapes' y (z: plane)."""
    kind, origin, axis = int(row[S.KIND]), row[S.ORIGIN], row[S.AXIS]
    if kind == S.CYLINDER:
        return _pose(_basis(axis, 1), origin)
    if kind == S.CONE:
        return _pose(_basis(-axis, 1), origin)
    if kind == S.BOX:
        return _pose(row[S.ROTATION].reshape(3, 3), origin)
    if kind == S.PLANE:
        near = np.array([0.4, 0.0, 0.0])  # the slab is centred near the arm's workspace
        return _pose(_basis(axis, 2), near - np.dot(near - origin, axis) * axis)
    return _pose(None, origin)


def _shape(row: np.ndarray, grow: float = 0.0, side: float = 2.0,
           thickness: float = 0.02) -> tuple[Any, np.ndarray]:
    """The solid of an obstacle's or a surface's row, grown by ``grow`` [m] (a margin's shell).

    Returns Meshcat's geometry and its pose in the group's frame (:func:`_obstacle_matrix`):
    a cylinder stands on its base, a cone hangs from its apex (a grown cone's apex lies
    ``grow / sin(angle)`` behind), a plane is the half-space behind it as a square slab
    ``side`` [m] wide and ``thickness`` [m] thick, its top face on the plane (grown: the
    layer ``grow`` thick above it).
    """
    from meshcat.geometry import Box, Cylinder, Sphere

    kind, radius, length = int(row[S.KIND]), float(row[S.RADIUS]), float(row[S.LENGTH])
    offset = np.zeros(3)
    if kind == S.SPHERE:
        geometry = Sphere(radius + grow)
    elif kind == S.CYLINDER:
        geometry = Cylinder(length + 2 * grow, radius + grow)
        offset[1] = length / 2
    elif kind == S.BOX:
        geometry = Box((2 * row[S.HALF] + 2 * grow).tolist())
    elif kind == S.CONE:
        slope, behind = math.tan(row[S.ANGLE]), grow / math.sin(row[S.ANGLE])
        height = length + grow + behind
        geometry = Cylinder(height, radiusTop=0.0, radiusBottom=height * slope)
        offset[1] = behind - height / 2
    elif grow:
        geometry, offset[2] = Box([side, side, grow]), grow / 2
    else:
        geometry, offset[2] = Box([side, side, thickness]), -thickness / 2
    return geometry, _pose(None, offset)


def _obstacle(path: str, row: np.ndarray) -> _Item:
    """An obstacle's body and its margin's translucent shell, from its row."""
    body, at = _shape(row)
    shell, shell_at = _shape(row, grow=float(row[S.MARGIN]))
    commands = (_placed(f"{path}/body", _solid(body, _OBSTACLE), at)
                + _placed(f"{path}/margin", _solid(shell, _OBSTACLE, 0.18), shell_at))
    return _Item(path, commands, _obstacle_matrix(row))


def _surface(path: str, row: np.ndarray) -> _Item:
    """A contact surface, solid (opaque), from its row; a plane as a thin square slab."""
    body, at = _shape(row, side=SURFACE_SIDE, thickness=SURFACE_THICKNESS)
    return _Item(path, _placed(f"{path}/body", _solid(body, _SURFACE), at),
                 _obstacle_matrix(row))


def _constraint(path: str, row: np.ndarray) -> _Item:
    """A compliance constraint's shape, translucent, from its row."""
    from meshcat.commands import SetObject
    from meshcat.geometry import Box, Cylinder, Sphere

    kind, point, direction, radius = int(row[0]), row[1:4], row[4:7], float(row[7])
    if kind == S.LINE:
        shape, matrix = Cylinder(2.0, 0.004), _pose(_basis(direction, 1), point)
    elif kind == S.PLANE_CONSTRAINT:
        shape, matrix = Box([0.6, 0.6, 0.002]), _pose(_basis(direction, 2), point)
    elif kind == S.CIRCLE:
        shape, matrix = _ring(radius, 0.005), _pose(_basis(direction, 2), point)
    else:
        shape, matrix = Sphere(radius), _pose(None, point)
    opacity = 0.3 if kind in (S.PLANE_CONSTRAINT, S.SPHERE_CONSTRAINT) else 0.7
    solid = _solid(shape, _CONSTRAINT, opacity)
    return _Item(path, [_command(SetObject(solid, path=_at(f"{path}/shape")))], matrix)


# -- the consumers of frames: the live page and the recording --------------------------------


class _Channel:
    """What one consumer of frames has been given, so that it gets only the changes.

    The obstacles and the constraint (items) and the visibility of the set-point and the
    force arrow are compared here; the arm's poses by each subclass, in :meth:`frame`.
    """

    def __init__(self, view: View) -> None:
        self.view = view
        self.started = False
        self.shown: dict[str, bool] = {}
        self.items: dict[str, int] = {}  # path -> its moves when last sent
        self.version = -1

    def update(self, t: float) -> None:
        """Take the view's current frame, at time ``t`` [s]."""
        view = self.view
        if not self.started:
            self.start()
            self.started = True
        for path, flag in view._shown.items():
            if self.shown.get(path) is not flag:
                self.visible(path, flag)
                self.shown[path] = flag
        if self.version != view._version:
            items = self.items
            if len(items) != len(view._items) or any(i.path not in items for i in view._items):
                current = {item.path for item in view._items}
                for path in [p for p in items if p not in current]:
                    self.remove(path)
                    del items[path]
            for item in view._items:
                if item.path not in items:
                    self.create(item)
                    items[item.path] = -1
                if items[item.path] != item.moves:
                    self.move_item(item)
                    items[item.path] = item.moves
            self.version = view._version
        self.frame(t)

    def start(self) -> None:
        """The fixed scene: the arm's solids, the camera."""

    def create(self, item: _Item) -> None:
        """A new obstacle or constraint."""

    def remove(self, path: str) -> None:
        """An obstacle forgotten, a constraint ended."""

    def visible(self, path: str, visible: bool) -> None:
        """Show or hide the set-point or the force arrow."""

    def move_item(self, item: _Item) -> None:
        """An obstacle or a constraint moved (to ``item.matrix``)."""

    def frame(self, t: float) -> None:
        """The arm's poses (the view's ``_matrices``), and the end of the frame."""


class _Live(_Channel):
    """Sends the frames to the server, one non-blocking message per frame.

    Every frame carries all the arm's poses (an ``A`` record: about 2 kB of ``set_transform``
    records); the server keeps only the latest and passes on, at most every 12 ms, the poses
    that changed, so that its work does not grow with the frame rate.
    """

    def __init__(self, view: View, server: _Server) -> None:
        super().__init__(view)
        self.server = server
        self.heads, self.offsets = _transform_heads(view._paths)
        self.out = np.empty(self.heads.size + 16 * 9 * len(view._paths), dtype=np.uint8)
        self.little = sys.byteorder == "little"
        self.encode = _kernels()[2]
        self.poses_head = _POSES + struct.pack(">HI", 0, self.out.size)
        self.batch: list[bytes] = []
        self.backlog: list[bytes] = []

    def start(self) -> None:
        self.batch += [_record(c) for c in self.view._static]

    def create(self, item: _Item) -> None:
        self.batch += [_record(c) for c in item.commands]

    def remove(self, path: str) -> None:
        from meshcat.commands import Delete

        self.batch.append(_record(_command(Delete(_at(path)))))

    def visible(self, path: str, visible: bool) -> None:
        from meshcat.commands import SetProperty

        self.batch.append(_record(_command(SetProperty("visible", visible, _at(path)))))

    def move_item(self, item: _Item) -> None:
        self.batch.append(item.record())

    def frame(self, t: float) -> None:
        size = self.encode(self.view._matrices, self.heads, self.offsets, self.little, self.out)
        batch = self.batch
        batch.append(self.poses_head + self.out[:size].tobytes())
        if self.server.send(b"".join(self.backlog + batch) if self.backlog else b"".join(batch)):
            self.backlog = []
        else:  # the server is behind: keep what makes the scene; the poses come again
            self.backlog += [r for r in batch[:-1] if r[:1] != _SET_TRANSFORM]
            self.items = {path: -1 for path in self.items}
            self.version = -1
        self.batch = []


class _Recording(_Channel):
    """Keeps the frames, for one Meshcat animation of the whole run; :meth:`html` writes it.

    The arm's poses are kept whole at every frame (float32, 64 bytes a part); key frames are
    chosen at the end, where a value changes.
    """

    def __init__(self, view: View) -> None:
        super().__init__(view)
        self.scene: list[Command] = []
        self.times: list[float] = []
        self.poses: list[np.ndarray] = []
        self.keys: dict[str, list[tuple[int, np.ndarray]]] = {}
        self.shows: dict[str, list[tuple[int, bool]]] = {}

    def update(self, t: float) -> None:
        self.times.append(t)
        super().update(t)

    def show(self, path: str, visible: bool) -> None:
        frame = len(self.times) - 1
        shows = self.shows.setdefault(path, [(0, False)] if frame else [])
        shows.append((frame, visible))

    def start(self) -> None:
        self.scene += self.view._static

    def create(self, item: _Item) -> None:
        self.scene += item.commands
        self.show(item.path, True)

    def remove(self, path: str) -> None:
        self.show(path, False)

    def visible(self, path: str, visible: bool) -> None:
        self.show(path, visible)

    def move_item(self, item: _Item) -> None:
        frame = len(self.times) - 1
        keys = self.keys.setdefault(item.path, [])
        if keys and keys[-1][0] < frame - 1:  # it held still until the last frame
            keys.append((frame - 1, keys[-1][1]))
        keys.append((frame, item.matrix))

    def frame(self, t: float) -> None:
        self.poses.append(self.view._matrices.astype(np.float32))

    def tracks(self) -> dict[str, list[tuple[int, np.ndarray]]]:
        """Every moving path's key frames: where its pose changes, and the frames around."""
        tracks = dict(self.keys)
        if not self.poses:
            return tracks
        poses = np.array(self.poses)  # (frames, parts, 4, 4)
        moved = np.zeros(poses.shape[:2], dtype=bool)
        moved[1:] = np.abs(np.diff(poses, axis=0)).max(axis=(2, 3)) > _TOLERANCE
        keep = moved.copy()
        keep[:-1] |= moved[1:]
        keep[0] = keep[-1] = True
        for k, path in enumerate(self.view._paths):
            tracks[path] = [(int(f), poses[f, k]) for f in np.flatnonzero(keep[:, k])]
        return tracks

    def animation(self) -> Command:
        """The ``set_animation`` command of the whole run (times from 0 [s]), in float32.

        Meshcat's :mod:`meshcat.animation` holds the tracks; they are filled here, not by its
        ``at_frame(...).set_transform`` (which inserts one frame at a time and drops the
        scale that the links' unit cylinders need), with the key frames of :meth:`tracks`
        and every frame's quaternion from one vectorised call. Times are in seconds (clips at
        1 frame per second); the animation plays once and stays at its end.
        """
        from meshcat.animation import Animation, AnimationClip, AnimationTrack
        from meshcat.commands import SetAnimation
        from scipy.spatial.transform import Rotation

        times = np.asarray(self.times) - (self.times[0] if self.times else 0.0)
        end = len(times) - 1
        tracks = self.tracks()
        clips = {}
        for path in sorted(set(tracks) | set(self.shows)):
            clip = AnimationClip(fps=1)
            keys = tracks.get(path, [])
            if keys:
                if keys[-1][0] < end:
                    keys = [*keys, (end, keys[-1][1])]
                at = times[[frame for frame, _ in keys]].tolist()
                matrices = np.array([m for _, m in keys], dtype=float)
                scale = np.linalg.norm(matrices[:, :3, :3], axis=1)
                rotation = matrices[:, :3, :3] / scale[:, None, :]
                quaternions = Rotation.from_matrix(rotation).as_quat()  # x, y, z, w: three.js'
                values = [("position", "vector3", matrices[:, :3, 3]),
                          ("quaternion", "quaternion", quaternions)]
                if np.abs(scale - 1.0).max() > 1e-4:
                    values.append(("scale", "vector3", scale))
                for name, kind, value in values:
                    clip.tracks[name] = AnimationTrack(name, kind, at, value.tolist())
            shows = self.shows.get(path, [])
            if shows:
                clip.tracks["visible"] = AnimationTrack(
                    "visible", "boolean", [float(times[frame]) for frame, _ in shows]
                    + [float(times[end])], [flag for _, flag in shows] + [shows[-1][1]])
            clips[_at(path)] = clip
        data = SetAnimation(Animation(clips), play=True, repetitions=1).lower()
        data["options"].update(loopMode=2200, clampWhenFinished=True)  # THREE.LoopOnce
        return _pack(data, precision="single")

    def html(self) -> str:
        """The recording as one HTML page: Meshcat's viewer, the scene and the animation."""
        script = (_viewer_root() / "main.min.js").read_text(encoding="utf-8")
        commands = [*self.scene, self.animation()]
        blobs = ",\n".join(f'"{base64.b64encode(data).decode()}"' for _, _, data in commands)
        page = _page("COSMOS recording", "<script>/*SCRIPT*/</script>", _REPLAY)
        return page.replace("/*COMMANDS*/", blobs).replace("/*SCRIPT*/", script)


def _page(title: str, script: str, body: str) -> str:
    """A page of Meshcat's viewer: ``script`` is its code (or a link to it), ``body`` runs last.

    The camera looks at the arm's workspace, (0.3, 0, 0.4) m, from (0.9, 1.3, 0.8) m in the
    base frame; three.js' frame has y up: (x, y, z) there is (x, -z, y) in the base frame.
    """
    return f"""<!DOCTYPE html>
<html>
<head>
<meta charset="utf-8">
<title>{title}</title>
<link rel="icon" href="data:,">
<style>body {{ margin: 0; }} #meshcat-pane {{ width: 100vw; height: 100vh; overflow: hidden; }}
</style>
</head>
<body>
<div id="meshcat-pane"></div>
{script}
<script>
var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
viewer.camera.position.set(0.9, 0.8, -1.3);
viewer.controls.target.set(0.3, 0.4, 0.0);
viewer.controls.update();
{body}
</script>
</body>
</html>
"""


#: The live page: the viewer connects to the server's web socket.
_LIVE_PAGE = _page("COSMOS view", '<script src="main.min.js"></script>', """\
const handle_command = viewer.handle_command.bind(viewer);
viewer.handle_command = (command) => {  // the server's "drawn?": answer once it is on screen
    if (command.type === "cosmos_drawn?") {
        requestAnimationFrame(() => requestAnimationFrame(() => viewer.connection.send("drawn")));
    } else {
        handle_command(command);
    }
};
try {
    viewer.connect();
} catch (e) {
    console.info("not connected to the COSMOS view's server: ", e);
}""")

#: What a recording's page runs: each command, base64-encoded, in order.
_REPLAY = """for (const text of [/*COMMANDS*/]) {
    const bytes = atob(text);
    const data = new Uint8Array(bytes.length);
    for (let i = 0; i < bytes.length; i++) data[i] = bytes.charCodeAt(i);
    viewer.handle_command_bytearray(data);
}"""


def _viewer_root() -> Path:
    """Meshcat's viewer files (``index.html``, ``main.min.js``), without importing Meshcat."""
    spec = importlib.util.find_spec("meshcat")
    if spec is None or not spec.submodule_search_locations:
        raise ViewError("the 3D view needs the meshcat package (pip install meshcat)")
    return Path(next(iter(spec.submodule_search_locations))) / "viewer" / "dist"


# -- the server process, from the view's side ------------------------------------------------


class _Server:
    """The server subprocess: starts it, sends it batches through its standard input, stops it.

    The pipe is non-blocking and its reader looks at it every 12 ms: a batch costs the servo
    one ``write``, and wakes nobody.

    Args:
        host: the address the web server listens on.
        port: its port; None: the first free one from :data:`DEFAULT_PORT`.
        timeout: how long the server may take to start [s].

    Raises:
        ViewError: the server did not start (the port is taken, the address is not this
            machine's, or it did not answer within ``timeout``).
    """

    def __init__(self, host: str, port: int | None, timeout: float = START_TIMEOUT, *,
                 wait: bool = True) -> None:
        self._closed = False
        self._timeout = timeout
        self._deadline = time.monotonic() + timeout
        command = [sys.executable, "-m", "cosmos.observers.view", "--host", host]
        if port is not None:
            command += ["--port", str(port)]
        env = dict(os.environ)
        package_parent = str(Path(__file__).resolve().parents[2])
        env["PYTHONPATH"] = os.pathsep.join(
            p for p in (package_parent, env.get("PYTHONPATH")) if p)
        self._log = tempfile.TemporaryFile()
        self.process = subprocess.Popen(
            command, stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=self._log,
            bufsize=0, env=env, start_new_session=True)  # Ctrl-C goes to us, not to it
        atexit.register(self._kill)
        assert self.process.stdin is not None
        self._inlet = self.process.stdin.fileno()
        os.set_blocking(self._inlet, False)
        try:  # room for a second of frames while the server looks away
            fcntl.fcntl(self._inlet, getattr(fcntl, "F_SETPIPE_SZ", 1031), 1 << 20)
        except OSError:
            pass
        self._unsent = b""
        self._buffer = b""
        self.url = ""
        if wait:
            self.wait_ready()

    def wait_ready(self) -> None:
        """Wait until the server listens (at most ``timeout`` from its start); sets ``url``.

        Raises:
            ViewError: it did not start (the server is stopped).
        """
        try:
            lines = {}
            while "ready" not in lines:
                line = self._line(self._deadline)
                if line is None:
                    self._kill()
                    raise ViewError(self._failure(
                        f"the view's server did not start within {self._timeout:g} s"))
                key, _, value = line.partition("=")
                if key == "error":
                    raise ViewError(value)
                lines[key] = value
            self.url = lines["web_url"]
        except BaseException:
            self.close()
            raise

    def _line(self, deadline: float) -> str | None:
        """The server's next line on its standard output, or None at ``deadline`` or its end."""
        stdout = self.process.stdout
        assert stdout is not None
        while b"\n" not in self._buffer:
            left = deadline - time.monotonic()
            if left <= 0 or not select.select([stdout], [], [], left)[0]:
                return None
            chunk = os.read(stdout.fileno(), 4096)
            if not chunk:
                return None
            self._buffer += chunk
        line, _, self._buffer = self._buffer.partition(b"\n")
        return line.decode(errors="replace").strip()

    def _failure(self, message: str) -> str:
        """``message``, with the last lines the server wrote on its standard error."""
        self._log.seek(0)
        tail = self._log.read().decode(errors="replace").strip().splitlines()[-3:]
        return message + (": " + " | ".join(tail) if tail else "")

    def wait_for_browser(self, timeout: float) -> bool:
        """Wait until a browser shows the page, at most ``timeout`` [s]; True if one does."""
        deadline = time.monotonic() + timeout
        while True:
            line = self._line(deadline)
            if line is None:
                return False
            if line == "browser":
                return True

    def _write(self, data: bytes) -> bytes:
        """Write what the pipe takes of ``data``; returns the rest."""
        try:
            return data[os.write(self._inlet, data):]
        except BlockingIOError:
            return data
        except OSError:  # the server is gone: nobody to send to
            return b""

    def send(self, batch: bytes) -> bool:
        """Queue a batch for the server without waiting; False if the pipe is still full."""
        if self._unsent:
            self._unsent = self._write(self._unsent)
            if self._unsent:
                return False
        self._unsent = self._write(struct.pack(">I", len(batch)) + batch)
        return True

    def flush(self, timeout: float) -> bool:
        """Wait until the pipe has taken every queued byte, at most ``timeout`` [s].

        (A scene of meshes is megabytes: it goes before the run starts, not a pipe's worth
        per frame.) True if it has.
        """
        deadline = time.monotonic() + timeout
        while self._unsent and self.process.poll() is None:
            left = deadline - time.monotonic()
            if left <= 0:
                break
            select.select([], [self._inlet], [], min(left, 0.05))
            self._unsent = self._write(self._unsent)
        return not self._unsent

    def close(self) -> None:
        """Let the server pass on what it has, then stop it (killed after 3 s); idempotent."""
        if self._closed:
            return
        self._closed = True
        deadline = time.monotonic() + 1.0
        while self._unsent and time.monotonic() < deadline and self.process.poll() is None:
            time.sleep(0.005)
            self._unsent = self._write(self._unsent)
        assert self.process.stdin is not None
        self.process.stdin.close()  # the end of its input: it passes on the rest and exits
        try:
            self.process.wait(timeout=3.0)
        except subprocess.TimeoutExpired:
            pass
        self._kill()
        if self.process.stdout is not None:
            self.process.stdout.close()
        self._log.close()
        atexit.unregister(self._kill)

    def _kill(self) -> None:
        """Stop the server at once (also at exit, if nothing stopped it before)."""
        if self.process.poll() is None:
            self.process.kill()
            try:
                self.process.wait(timeout=3.0)
            except subprocess.TimeoutExpired:
                pass


# -- the observer -----------------------------------------------------------------------------


class View:
    """The servo loop in 3D: a live page, a recording, or both.

    Args:
        robot: the arm (its capsules give the solids; its model the frames).
        serve: start the web server and stream to it.
        host: the address it listens on (default: this machine only).
        port: its port; None: the first free one from 7000.
        record: where to write the recording (an HTML file), or None.
        fps: live frames per simulated second (at least; decimated from the servo rate).
        record_fps: recorded frames per simulated second.

    Attributes:
        url: the page's address (None when not serving).
        record: the recording's path (None when not recording).

    Raises:
        ViewError: the server cannot start, or the recording cannot be written.

    Add it to the loop's observers; :meth:`wait_for_browser` lets a run wait for someone to
    watch it; :meth:`close` (also the end of a ``with`` block) draws the last state, writes
    the recording and stops the server.
    """

    def __init__(self, robot: Robot, *, serve: bool = True, host: str = "127.0.0.1",
                 port: int | None = None, record: str | os.PathLike[str] | None = None,
                 fps: float = 30.0, record_fps: float = RECORD_FPS) -> None:
        import pinocchio as pin

        from cosmos.control.setpoint import TaskMode

        self._pin = pin
        self._joint_mode = TaskMode.JOINT
        self.fps, self.record_fps = float(fps), float(record_fps)
        if not self.fps > 0 or not self.record_fps > 0:
            raise ViewError(f"frame rates must be > 0, got {fps} and {record_fps}")
        if port is not None and not 0 < port < 65536:
            raise ViewError(f"the view's port must be 1 to 65535, got {port}")
        self.record = Path(record) if record is not None else None
        if self.record is not None:
            try:
                self.record.write_text("", encoding="utf-8")
            except OSError as error:
                raise ViewError(f"cannot write '{record}': {error.strerror or error}") from None
        # the server starts while the scene is built (loading Meshcat takes about a second)
        self._server = _Server(host, port, wait=False) if serve else None
        try:
            self._setup_arm(robot)
            self._kernels = _kernels()
            if self._server is not None:
                self._server.wait_ready()
        except BaseException:
            if self._server is not None:
                self._server.close()
            if self.record is not None:
                self.record.unlink(missing_ok=True)
            raise
        self._setpoint_path, self._force_path = f"{_ROOT}/setpoint", f"{_ROOT}/force"
        self._contact_path = f"{_ROOT}/contact"
        self._shown = {self._setpoint_path: False, self._force_path: False,
                       self._contact_path: False}
        self._items: list[_Item] = []
        self._version = 0
        self._obstacles: dict[str, _Item] = {}
        self._names: list[str] = []
        self._rows = np.zeros((0, S.ROW))
        self._which = np.zeros(0, dtype=np.int64)  # the rows that moved
        self._counts: dict[str, int] = {}
        self._constraint_row = np.zeros(S.CONSTRAINT_ROW)
        self._constraint: _Item | None = None
        self._surfaces: dict[str, _Item] = {}
        self._surface_rows: dict[str, np.ndarray] = {}
        self._model: Any = None
        self._loop: ServoLoop | None = None
        self._ticks = 0
        self._next_live = self._next_record = 0
        self._live_every = self._record_every = 1
        self._live: _Live | None = None
        self._recording = _Recording(self) if self.record is not None else None
        self.url: str | None = None
        self._closed = False
        if self._server is not None:
            self.url = self._server.url
            home = robot.posture("home")
            self._place_arm(robot.model, home, np.zeros(3))
            self._live = _Live(self, self._server)
            self._live.update(0.0)  # the scene at once: a page opened before the run shows it
            self._server.flush(START_TIMEOUT)

    @property
    def server_pid(self) -> int | None:
        """The server process' id (None when not serving)."""
        return self._server.process.pid if self._server else None

    def _setup_arm(self, robot: Robot) -> None:
        """The arm's solids: its meshes, or its capsules and joints; the tool's triad."""
        from meshcat.commands import SetObject, SetProperty
        from meshcat.geometry import Cylinder, Sphere, triad

        meshes = _visual_meshes(robot)
        capsules = robot.spec.capsules if meshes is None else ()
        frames: list[str] = [] if meshes is None else ["tool"]
        for capsule in capsules:
            frames += [n for n in (capsule.start, capsule.end) if n not in frames]
        self._frame_names = frames
        self._start = np.array([frames.index(c.start) for c in capsules], dtype=int)
        self._end = np.array([frames.index(c.end) for c in capsules], dtype=int)
        joints = [n for n in frames if n != "universe"] if meshes is None else []
        self._joints = np.array([frames.index(n) for n in joints], dtype=int)
        joint_radii = [max(c.radius for c in capsules if n in (c.start, c.end)) for n in joints]
        arm = f"{_ROOT}/arm"
        self._paths = [f"{arm}/{c.name}" for c in capsules] + [f"{arm}/joint_{n}" for n in joints]
        self._paths += [f"{arm}/tool_frame", f"{_ROOT}/setpoint", f"{_ROOT}/force/shaft",
                        f"{_ROOT}/force/head", f"{_ROOT}/contact/shaft", f"{_ROOT}/contact/head"]
        self._geometry = meshes[0] if meshes is not None else None
        if self._geometry is not None:
            self._geometry_data = self._pin.GeometryData(self._geometry)
            oMg = self._geometry_data.oMg  # (views into it, refreshed at every frame)
            self._mesh_rotations = tuple(g.rotation for g in oMg)
            self._mesh_positions = tuple(g.translation for g in oMg)
        self._first_mesh = len(self._paths)
        objects_of_meshes = meshes[1] if meshes is not None else []
        self._paths += [path for path, _, _ in objects_of_meshes]
        self._mesh_scale = np.array([scale for _, _, scale in objects_of_meshes]).reshape(-1, 4, 4)
        n_caps, n_joints = len(capsules), len(joints)
        self._triad = n_caps + n_joints
        self._setpoint, self._shaft, self._head = self._triad + 1, self._triad + 2, self._triad + 3
        self._contact_shaft, self._contact_head = self._triad + 4, self._triad + 5
        self._matrices = np.tile(np.eye(4), (len(self._paths), 1, 1))
        objects = [(f"{_ROOT}/floor", _floor()), (self._paths[self._triad], triad(0.08)),
                   (self._paths[self._setpoint], _solid(Sphere(0.015), _SETPOINT, 0.8))]
        objects += [(path, _solid(Cylinder(1.0, capsule.radius),
                                  _ARM if capsule.protected else _BASE))
                    for capsule, path in zip(capsules, self._paths, strict=False)]
        objects += [(path, _solid(Sphere(radius), _JOINT))
                    for radius, path in zip(joint_radii, self._paths[n_caps:], strict=False)]
        for shaft, head, color in ((self._shaft, self._head, _FORCE),
                                   (self._contact_shaft, self._contact_head, _CONTACT)):
            cone = Cylinder(_ARROW_HEAD, radiusTop=0.0, radiusBottom=0.018)  # apex at +y
            objects += [(self._paths[shaft], _solid(Cylinder(1.0, 0.007), color)),
                        (self._paths[head], _solid(cone, color))]
        objects += [(path, obj) for path, obj, _ in objects_of_meshes]
        static = [_command(SetProperty("visible", False, _at("/Grid")))]
        static += [_command(SetObject(obj, path=_at(path))) for path, obj in objects]
        if meshes is None:  # (a URDF's base link has its own mesh)
            static += _placed(f"{arm}/base", _solid(Cylinder(0.03, 0.16), _BASE),
                              _pose(_basis(np.array([0, 0, 1.0]), 1), (0.0, 0.0, 0.015)))
        self._static = static

    # -- per tick ---------------------------------------------------------------------------

    def on_tick(self, loop: ServoLoop) -> None:
        """Count; on a frame's tick, draw the loop's state and send the changes."""
        ticks = self._ticks
        self._ticks = ticks + 1
        live = self._live if ticks >= self._next_live else None
        record = self._recording if ticks >= self._next_record else None
        if live is None and record is None:
            return
        if self._loop is None:
            self._live_every = max(1, int(loop.rate // self.fps))
            self._record_every = max(1, int(loop.rate // self.record_fps))
        self._frame(loop)
        if live is not None:
            self._next_live = ticks + self._live_every
            live.update(loop.t)
        if record is not None:
            self._next_record = ticks + self._record_every
            record.update(loop.t)

    def _frame(self, loop: ServoLoop) -> None:
        """Compute the frame: every part's pose, what is shown, the obstacles, the constraint."""
        self._loop = loop
        self._last_frame_tick = self._ticks
        controller = loop.controller
        # the controller's copy of the model: it follows TOOL statements
        self._place_arm(controller.robot.model, loop.arm.q, controller.target)
        matrices, (_, arrow, _, same, _) = self._matrices, self._kernels
        shown = self._shown
        shown[self._setpoint_path] = loop.mode is not self._joint_mode
        force = loop.arm.force
        pushing = bool(force.any())
        shown[self._force_path] = pushing
        if pushing:
            arrow(force, self._tool_position, FORCE_SCALE, _ARROW_HEAD, False, matrices,
                  self._shaft, self._head)
        # the simulator's surfaces {name: obstacle-style row} and the force they exert on the
        # tool (3,) [N], base frame: read where the simulator keeps them
        surfaces = getattr(loop.arm, "surface_shapes", None) or {}
        contact = getattr(loop.arm, "contact_force", None)
        touching = contact is not None and bool(np.any(contact))
        shown[self._contact_path] = touching
        if touching:
            arrow(contact, self._tool_position, CONTACT_SCALE, _ARROW_HEAD, True, matrices,
                  self._contact_shaft, self._contact_head)
        if surfaces.keys() != self._surface_rows.keys() or any(
                not np.array_equal(row, self._surface_rows[name])
                for name, row in surfaces.items()):
            self._sync_surfaces(surfaces)
        obstacles = controller.obstacles
        rows = obstacles.rows[:obstacles.count]
        if obstacles.names != self._names or not same(rows, self._rows):
            self._sync_obstacles(obstacles.names, rows)
        constraint = controller.constraint  # the compliance in effect (kind 0: none)
        if constraint[0] != self._constraint_row[0] or (constraint[0] and not np.array_equal(
                constraint, self._constraint_row)):
            self._sync_constraint(constraint)

    def _place_arm(self, model: Any, q: np.ndarray, target: np.ndarray) -> None:
        """The arm's parts at joint angles ``q`` [rad], the set-point at ``target`` [m]."""
        if model is not self._model:
            self._attach(model)
        self._pin.framesForwardKinematics(model, self._data, q)
        self._kernels[0](self._points, self._start, self._end, self._joints,
                         self._tool_rotation, self._tool_position, target, self._matrices)
        if self._geometry is not None:
            self._pin.updateGeometryPlacements(model, self._data, self._geometry,
                                               self._geometry_data)
            _mesh_kernel()(self._mesh_rotations, self._mesh_positions, self._mesh_scale,
                           self._first_mesh, self._matrices)

    def _attach(self, model: Any) -> None:
        """Kinematics of ``model``: its data, and views of the frames the parts are put on."""
        self._model, self._data = model, model.createData()
        placements = self._data.oMf
        self._points = tuple(placements[model.getFrameId(n)].translation
                             for n in self._frame_names)
        tool = placements[model.getFrameId("tool")]
        self._tool_rotation, self._tool_position = tool.rotation, tool.translation

    def _sync_obstacles(self, names: list[str], rows: np.ndarray) -> None:
        """Follow the obstacle field: new obstacles, forgotten ones, moved ones."""
        if names == self._names:  # the same obstacles: some moved (or one was redefined)
            which = self._which
            count = self._kernels[4](rows, self._rows, _WHERE, which)
            if count >= 0:  # they only moved: the quick way
                for i in which[:count]:
                    self._obstacles[names[i]].shift(rows[i])
                self._rows[:] = rows
                self._version += 1
                return
        kept: dict[str, _Item] = {}  # each obstacle kept (and shifted), or made anew
        for name, row in zip(names, rows, strict=True):
            at = self._names.index(name) if name in self._names else -1
            if at >= 0 and not ((row != self._rows[at]) & ~_WHERE).any():
                kept[name] = self._obstacles[name]
                if (row != self._rows[at]).any():
                    kept[name].shift(row)
            else:
                kept[name] = _obstacle(self._new_path("obstacles", name), row)
        self._obstacles = kept
        self._names = list(names)
        self._which = np.zeros(len(names), dtype=np.int64)
        self._rows = rows.copy()
        self._changed()

    def _sync_surfaces(self, surfaces: dict[str, np.ndarray]) -> None:
        """Follow the simulator's surfaces: new ones, removed ones, changed ones (made anew)."""
        kept = {}
        for name, row in surfaces.items():
            old = self._surface_rows.get(name)
            kept[name] = (self._surfaces[name] if old is not None and np.array_equal(row, old)
                          else _surface(self._new_path("surfaces", name), np.asarray(row)))
        self._surfaces = kept
        self._surface_rows = {name: np.array(row, dtype=float) for name, row in surfaces.items()}
        self._changed()

    def _sync_constraint(self, row: np.ndarray) -> None:
        self._constraint_row = row.copy()
        self._constraint = (None if row[0] == 0 else
                            _constraint(self._new_path("constraint", "c"), row))
        self._changed()

    def _new_path(self, group: str, name: str) -> str:
        """A fresh path for a new thing: ``name``, then ``name_2``..., so none is reused."""
        key = f"{group}/{name}"
        count = self._counts[key] = self._counts.get(key, 0) + 1
        return f"{_ROOT}/{key}" + (f"_{count}" if count > 1 else "")

    def _changed(self) -> None:
        self._items = [*self._obstacles.values(), *self._surfaces.values()]
        if self._constraint is not None:
            self._items.append(self._constraint)
        self._version += 1

    # -- around the run ---------------------------------------------------------------------

    def wait_for_browser(self, timeout: float) -> bool:
        """Wait until a browser shows the page, at most ``timeout`` [s]; True if one does."""
        return self._server.wait_for_browser(timeout) if self._server else False

    def close(self) -> None:
        """Draw the last state, write the recording and stop the server (safe to repeat)."""
        if self._closed:
            return
        self._closed = True
        try:
            loop = self._loop
            if loop is not None and self._ticks > self._last_frame_tick:
                self._frame(loop)
                for channel in (self._live, self._recording):
                    if channel is not None:
                        channel.update(loop.t)
            if self._recording is not None and self.record is not None:
                try:
                    self.record.write_text(self._recording.html(), encoding="utf-8")
                except OSError as error:
                    raise ViewError(f"cannot write the recording '{self.record}': "
                                    f"{error.strerror or error}") from None
        finally:
            if self._server is not None:
                self._server.close()

    def __enter__(self) -> View:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


# -- the server process -----------------------------------------------------------------------


def _serve(host: str, port: int | None) -> int:
    """The web server, fed on standard input; prints its address, then ``ready``."""
    import errno
    import socket

    import tornado.ioloop
    import tornado.web
    import tornado.websocket
    import umsgpack

    def say(line: str) -> None:
        sys.stdout.write(line + "\n")
        sys.stdout.flush()

    nodes: dict[str, dict[str, Any]] = {}  # path -> object, transform, properties
    sockets: set[tornado.websocket.WebSocketHandler] = set()
    moves: dict[str, bytes] = {}  # the latest move of each obstacle, not yet passed on
    state: dict[str, Any] = {}  # "poses": the latest poses of the arm, not yet passed on
    loop = tornado.ioloop.IOLoop.current()

    def node(path: str) -> dict[str, Any]:
        return nodes.setdefault(path, {"object": None, "transform": None, "properties": {}})

    def forward(data: bytes) -> None:
        for ws in list(sockets):
            try:
                ws.write_message(data, binary=True)
            except tornado.websocket.WebSocketClosedError:
                sockets.discard(ws)

    def forward_moves() -> None:
        """Pass on the obstacles' and constraints' latest moves."""
        for data in moves.values():
            forward(data)
        moves.clear()

    def forward_poses() -> None:
        """Pass on the arm's poses that changed since they were last passed on."""
        poses = state.pop("poses", None)
        if poses is not None:
            for _, path, data in _records(poses):
                entry = node(path)
                if entry["transform"] != data:
                    entry["transform"] = data
                    forward(data)

    def apply(kind: bytes, path: str, data: bytes) -> None:
        if kind == _SET_TRANSFORM:  # an obstacle or a constraint moved
            node(path)["transform"] = data
            moves[path] = data
            return
        forward_moves()  # before what may delete them
        if kind == _DELETE:
            for key in [k for k in nodes if k == path or k.startswith(path + "/")]:
                del nodes[key]
        elif kind == _SET_OBJECT:
            node(path)["object"] = data
        else:  # a property: keep the latest value of each
            node(path)["properties"][umsgpack.unpackb(data)["property"]] = data
        forward(data)

    def drain() -> None:
        """Every 12 ms: take what the view wrote, keep its latest poses, pass on the changes."""
        chunks = []
        ended = False
        while True:
            try:
                chunk = os.read(inlet, 1 << 20)
            except BlockingIOError:
                break
            if not chunk:  # the view closed it, or its process ended: so do we
                ended = True
                break
            chunks.append(chunk)
        state["input"] = data = state.get("input", b"") + b"".join(chunks)
        at = 0
        while len(data) - at >= 4:
            (length,) = struct.unpack_from(">I", data, at)
            if len(data) - at - 4 < length:
                break
            for kind, path, command in _records(data[at + 4:at + 4 + length]):
                if kind == _POSES:
                    state["poses"] = command
                else:
                    apply(kind, path, command)
            at += 4 + length
        state["input"] = data[at:]
        if sockets:
            forward_moves()
            forward_poses()
        if ended:
            stop()

    class Page(tornado.web.StaticFileHandler):
        def set_extra_headers(self, path: str) -> None:
            self.set_header("Cache-Control", "no-store, no-cache, must-revalidate, max-age=0")

    class Index(tornado.web.RequestHandler):
        def get(self) -> None:
            self.set_header("Cache-Control", "no-store, no-cache, must-revalidate, max-age=0")
            self.write(_LIVE_PAGE)

    class Socket(tornado.websocket.WebSocketHandler):
        def open(self, *args: str, **kwargs: str) -> None:
            forward_moves()
            forward_poses()  # the scene up to date, then all of it to the new page
            for path in sorted(nodes):
                node = nodes[path]
                for data in (node["object"], *node["properties"].values(), node["transform"]):
                    if data is not None:
                        self.write_message(data, binary=True)
            self.write_message(umsgpack.packb({"type": "cosmos_drawn?"}), binary=True)
            sockets.add(self)

        def on_message(self, message: str | bytes) -> None:
            if message == "drawn":  # the page shows the scene: the view may start the run
                say("browser")

        def on_close(self) -> None:
            sockets.discard(self)

    def stop() -> None:
        if not poll.is_running():
            return
        poll.stop()
        forward_moves()
        forward_poses()
        for ws in list(sockets):
            ws.close()
        loop.call_later(0.2, loop.stop)

    app = tornado.web.Application([
        (r"/static/(?:index\.html)?", Index),
        (r"/static/(.*)", Page, {"path": str(_viewer_root()), "default_filename": "index.html"}),
        (r"/", Socket),
    ])
    candidates = [port] if port is not None else range(DEFAULT_PORT, DEFAULT_PORT + 100)
    for candidate in candidates:
        try:
            app.listen(candidate, address=host)
            break
        except OSError as error:  # taken, or not an address of this machine
            if error.errno == errno.EADDRINUSE and port is None:
                continue
            reason = "in use" if error.errno == errno.EADDRINUSE else error.strerror or error
            say(f"error=cannot listen on {host} port {candidate}: {reason}")
            return 1
    else:
        say(f"error=no free port on {host} from {DEFAULT_PORT} to {DEFAULT_PORT + 99}")
        return 1
    inlet = sys.stdin.fileno()
    os.set_blocking(inlet, False)
    poll = tornado.ioloop.PeriodicCallback(drain, 12)  # [ms]: a frame at most every 12 ms
    poll.start()
    shown_host = host if ":" not in host else f"[{host}]"
    if host in ("0.0.0.0", "::", ""):
        shown_host = socket.gethostname()
    say(f"web_url=http://{shown_host}:{candidate}/static/")
    say("ready")
    loop.start()
    return 0


def _main(argv: list[str] | None = None) -> int:
    import argparse

    parser = argparse.ArgumentParser(description="the COSMOS 3D view's server")
    parser.add_argument("--host", default="127.0.0.1")
    parser.add_argument("--port", type=int, default=None)
    args = parser.parse_args(argv)
    return _serve(args.host, args.port)


if __name__ == "__main__":
    sys.exit(_main())
