"""Messages <-> numbers, with the validation every node applies to what it receives.

Readers raise :class:`MessageError` (with a short ``reason`` used as a counter key) for a message
that must not be integrated: wrong joint names, wrong lengths, a wrong layout label, non-finite
values, a stamp that is not on the control grid. Nodes count those and never use the message.

Writers reuse one message object per publisher (``JointStateWriter``): publishing serializes the
message at once, so refilling the same object is safe and saves rebuilding the name list at 1 kHz.
"""

from __future__ import annotations

import array
import json
import math
from math import isfinite
import struct
from typing import Iterable, Mapping, Sequence

import numpy as np
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Point, WrenchStamped
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension, String
from visualization_msgs.msg import Marker, MarkerArray

from .layouts import label
from .timing import stamp_ns, step_index

_NS = 1_000_000_000


class MessageError(ValueError):
    """A received message is malformed. ``reason`` is a short counter key (e.g. ``"names"``)."""

    def __init__(self, reason: str, message: str):
        super().__init__(message)
        self.reason = reason


# --- time
# -----------------------------------------------------------------------------------------


def time_msg(ns: int) -> Time:
    """builtin_interfaces/Time of ``ns`` nanoseconds (ns >= 0)."""
    return Time(sec=int(ns // _NS), nanosec=int(ns % _NS))


def ns_of(stamp: Time) -> int:
    """Nanoseconds of a builtin_interfaces/Time."""
    return stamp.sec * _NS + stamp.nanosec


def step_of(stamp: Time, dt: float) -> int:
    """Control step k of a stamp (s = k dt). MessageError("stamp") if it is not on the grid.

    Tolerance: 1 us, far below any dt the schema allows and far above the rounding of
    :func:`dualarm_msgs_util.timing.stamp_ns`.
    """
    return step_of_ns(ns_of(stamp), dt)


def step_of_ns(ns: int, dt: float) -> int:
    """:func:`step_of` of a stamp in ns."""
    k = step_index(ns, dt)
    if k < 0 or abs(ns - stamp_ns(k, dt)) > 1000:
        raise MessageError("stamp", f"stamp {ns} ns is not on the control grid of dt = {dt!r} s")
    return k


def clock_msg(ns: int) -> Clock:
    return Clock(clock=time_msg(ns))


def _darray(values) -> array.array:
    """A float sequence as array('d') (what rclpy stores; assigning it skips per-element
    checks)."""
    if isinstance(values, np.ndarray):
        a = array.array("d")
        a.frombytes(np.ascontiguousarray(values, dtype=np.float64).tobytes())
        return a
    return array.array("d", [float(v) for v in values])


# --- sensor_msgs/JointState ----------------------------------------------------------------------


class JointStateWriter:
    """Builds JointState messages for a fixed list of joint names."""

    def __init__(self, names: Sequence[str]):
        self.names = list(names)
        self.msg = JointState()
        self.msg.name = list(self.names)

    def make(self, ns: int, position=None, velocity=None, effort=None) -> JointState:
        """The message stamped ``ns``; omitted fields are empty (as a command's position is)."""
        m = self.msg
        m.header.stamp = time_msg(ns)
        m.position = _darray(position) if position is not None else array.array("d")
        m.velocity = _darray(velocity) if velocity is not None else array.array("d")
        m.effort = _darray(effort) if effort is not None else array.array("d")
        return m


def joint_state_msg(
    ns: int, names: Sequence[str], position=None, velocity=None, effort=None
) -> JointState:
    """One JointState (a fresh object)."""
    w = JointStateWriter(names)
    return w.make(ns, position, velocity, effort)


def _finite_array(values, what: str, n: int) -> np.ndarray:
    if len(values) != n:
        raise MessageError("length", f"{what} has {len(values)} values, expected {n}")
    a = (
        np.frombuffer(values, dtype=np.float64)
        if isinstance(values, array.array)
        else np.asarray(values, dtype=float)
    )
    if not np.isfinite(a).all():
        raise MessageError("non_finite", f"{what} holds a non-finite value: {a.tolist()}")
    return a.copy()


def read_joint_state(
    msg: JointState,
    names: Sequence[str],
    fields: Iterable[str] = ("position", "velocity", "effort"),
) -> tuple[np.ndarray, ...]:
    """The requested ``fields`` of ``msg`` as (len(names),) float arrays, in ``names`` order.

    The message must name exactly ``names`` in that order (JointState from our graph always does).
    """
    if list(msg.name) != list(names):
        raise MessageError("names", f"joint names {list(msg.name)} != expected {list(names)}")
    n = len(names)
    return tuple(_finite_array(getattr(msg, f), f, n) for f in fields)


def read_joint_state_any_order(
    msg: JointState,
    names: Sequence[str],
    fields: Iterable[str] = ("position", "velocity", "effort"),
) -> tuple[np.ndarray, ...]:
    """Like :func:`read_joint_state` but accepts the joints in any order (and extra joints), as a
    ``joint_state_broadcaster`` may publish them; the result is in ``names`` order."""
    got = list(msg.name)
    try:
        idx = [got.index(j) for j in names]
    except ValueError:
        raise MessageError(
            "names", f"joint names {got} do not contain all of {list(names)}"
        ) from None
    out = []
    for f in fields:
        vals = getattr(msg, f)
        a = _finite_array(vals, f, len(got)) if len(vals) == len(got) else None
        if a is None:
            raise MessageError("length", f"{f} has {len(vals)} values for {len(got)} joint names")
        out.append(a[idx])
    return tuple(out)


# --- geometry_msgs/WrenchStamped (the tip force/torque sensors) -----------------------------


def wrench_msg(ns: int, frame_id: str, wrench, msg: WrenchStamped | None = None) -> WrenchStamped:
    """A WrenchStamped stamped ``ns`` in ``frame_id``; ``wrench`` (6,) = force (N), torque (N m).
    ``msg`` is refilled when given (publishing serializes at once)."""
    if msg is None:
        msg = WrenchStamped()
    msg.header.stamp = time_msg(ns)
    msg.header.frame_id = frame_id
    f, t = msg.wrench.force, msg.wrench.torque
    f.x, f.y, f.z, t.x, t.y, t.z = (float(v) for v in wrench)
    return msg


def read_wrench(msg: WrenchStamped, frame_id: str) -> np.ndarray:
    """(6,) force (N), torque (N m) of a WrenchStamped; MessageError ``frame`` unless it is in
    ``frame_id``, ``non_finite`` unless every component is finite."""
    if msg.header.frame_id != frame_id:
        raise MessageError("frame", f"frame_id {msg.header.frame_id!r} != expected {frame_id!r}")
    f, t = msg.wrench.force, msg.wrench.torque
    a = np.array([f.x, f.y, f.z, t.x, t.y, t.z], dtype=float)
    if not np.all(np.isfinite(a)):
        raise MessageError("non_finite", f"non-finite wrench {a.tolist()}")
    return a


# --- std_msgs/Float64MultiArray with a labelled layout
# ---------------------------------------------


def labelled_msg(
    fields: Sequence[str], values, msg: Float64MultiArray | None = None
) -> Float64MultiArray:
    """A labelled vector (layouts.py): dim[0].label = the field list, size = stride =
    len(fields)."""
    if len(values) != len(fields):
        raise ValueError(f"{len(values)} values for {len(fields)} fields {list(fields)}")
    if msg is None:
        msg = Float64MultiArray()
        msg.layout.dim = [
            MultiArrayDimension(label=label(fields), size=len(fields), stride=len(fields))
        ]
        msg.layout.data_offset = 0
    msg.data = _darray(values)
    return msg


def read_labelled(
    msg: Float64MultiArray, fields: Sequence[str], allow_inf: Sequence[str] = ()
) -> np.ndarray:
    """The values of a labelled vector, checked against ``fields``. ``allow_inf`` names fields that
    may be +-inf (e.g. ``friction_margin_N`` when not grasped); NaN is never accepted."""
    dims = msg.layout.dim
    if len(dims) != 1 or dims[0].label != label(fields) or dims[0].size != len(fields):
        got = dims[0].label if len(dims) == 1 else f"{len(dims)} dimensions"
        raise MessageError("layout", f"layout {got!r} != expected {label(fields)!r}")
    a = (
        np.frombuffer(msg.data, dtype=np.float64).copy()
        if isinstance(msg.data, array.array)
        else np.asarray(msg.data, dtype=float)
    )
    return check_labelled(dims[0].label, a, fields, allow_inf)


def float_array_msg(values) -> Float64MultiArray:
    """An unlabelled Float64MultiArray (the ros2_control JointGroupEffortController convention)."""
    msg = Float64MultiArray()
    msg.data = _darray(values)
    return msg


# --- events and diagnostics ----------------------------------------------------------------------


def _json_default(o):
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (np.floating, np.integer, np.bool_)):
        return o.item()
    return str(o)


def event_msg(t_s: float, kind: str, detail: Mapping | None = None) -> String:
    """One event ``{"t_s", "kind", "detail"}`` as JSON in a std_msgs/String."""
    return String(
        data=json.dumps(
            {"t_s": float(t_s), "kind": str(kind), "detail": dict(detail or {})},
            default=_json_default,
        )
    )


def parse_event(msg: String) -> dict:
    """The event dict of an event message; MessageError("event") if it is not one."""
    try:
        ev = json.loads(msg.data)
    except ValueError as exc:
        raise MessageError("event", f"event is not JSON: {exc}") from None
    if not isinstance(ev, dict) or not {"t_s", "kind", "detail"} <= set(ev):
        raise MessageError("event", f"event lacks t_s/kind/detail: {msg.data[:200]}")
    return ev


def diagnostic_msg(
    node: str, values: Mapping, *, ns: int = 0, level: int = 0, message: str = ""
) -> DiagnosticArray:
    """A DiagnosticArray with one status named ``node``; ``values`` become key/value strings."""
    st = DiagnosticStatus(level=bytes([level]), name=node, message=message, hardware_id="dualarm")
    st.values = [
        KeyValue(key=str(k), value=json.dumps(v, default=_json_default)) for k, v in values.items()
    ]
    arr = DiagnosticArray(status=[st])
    arr.header.stamp = time_msg(ns)
    return arr


def parse_diagnostic(status: DiagnosticStatus) -> dict:
    """The key/values of one DiagnosticStatus made by :func:`diagnostic_msg`."""
    out = {}
    for kv in status.values:
        try:
            out[kv.key] = json.loads(kv.value)
        except ValueError:
            out[kv.key] = kv.value
    return out


# --- raw CDR (XCDR1, what rmw_fastrtps sends) for the collector's bulk path
# ------------------------
# The collector takes ~13 messages per control step; decoding the serialized bytes directly is
# several
# times cheaper than building Python message objects. Only the two message shapes it reads are
# handled.


def _align(off: int, a: int) -> int:
    # CDR alignment counts from the end of the 4-byte encapsulation header
    r = (off - 4) % a
    return off if r == 0 else off + a - r


def _endian(buf) -> str:
    if len(buf) < 4 or buf[0] != 0 or buf[1] not in (0, 1):
        raise MessageError("cdr", "not a CDR message (bad encapsulation header)")
    return "<" if buf[1] == 1 else ">"


def _u32(buf, off: int, e: str) -> tuple[int, int]:
    off = _align(off, 4)
    return struct.unpack_from(e + "I", buf, off)[0], off + 4


def _string(buf, off: int, e: str) -> tuple[str, int]:
    n, off = _u32(buf, off, e)
    if n == 0 or off + n > len(buf):
        raise MessageError("cdr", "truncated string")
    return bytes(buf[off : off + n - 1]).decode("utf-8", "replace"), off + n


def _doubles(buf, off: int, e: str) -> tuple[np.ndarray, int]:
    n, off = _u32(buf, off, e)
    if n == 0:
        return np.empty(0), off
    off = _align(off, 8)
    if off + 8 * n > len(buf):
        raise MessageError("cdr", "truncated double sequence")
    return np.frombuffer(buf, dtype=e + "f8", count=n, offset=off).astype(np.float64), off + 8 * n


def parse_clock_raw(buf) -> int:
    """The time (ns) of a serialized ``rosgraph_msgs/Clock`` (``clock``: int32 sec, uint32
    nanosec)."""
    e = _endian(buf)
    if len(buf) < 12:
        raise MessageError("cdr", "truncated Clock")
    sec, nanosec = struct.unpack_from(e + "iI", buf, 4)
    return sec * _NS + nanosec


def parse_joint_state_raw(buf) -> tuple[int, list[str], np.ndarray, np.ndarray, np.ndarray]:
    """(stamp ns, names, position, velocity, effort) of a serialized sensor_msgs/JointState."""
    e = _endian(buf)
    try:
        sec, nsec = struct.unpack_from(e + "iI", buf, 4)
        _, off = _string(buf, 12, e)  # frame_id
        n, off = _u32(buf, off, e)
        names = []
        for _ in range(n):
            s, off = _string(buf, off, e)
            names.append(s)
        pos, off = _doubles(buf, off, e)
        vel, off = _doubles(buf, off, e)
        eff, off = _doubles(buf, off, e)
    except struct.error:
        raise MessageError("cdr", "truncated JointState") from None
    return sec * _NS + nsec, names, pos, vel, eff


def parse_labelled_raw(buf) -> tuple[str, np.ndarray]:
    """(dim[0].label or '', data) of a serialized std_msgs/Float64MultiArray."""
    e = _endian(buf)
    try:
        ndim, off = _u32(buf, 4, e)
        lab = ""
        for i in range(ndim):
            s, off = _string(buf, off, e)
            _, off = _u32(buf, off, e)  # size
            _, off = _u32(buf, off, e)  # stride
            if i == 0:
                lab = s
        _, off = _u32(buf, off, e)  # data_offset
        data, off = _doubles(buf, off, e)
    except struct.error:
        raise MessageError("cdr", "truncated Float64MultiArray") from None
    return lab, data


def check_labelled(
    lab: str,
    data: np.ndarray,
    fields: Sequence[str],
    allow_inf: Sequence[str] = (),
    allow_nan: Sequence[str] = (),
) -> np.ndarray:
    """The checks of :func:`read_labelled` on already decoded label and data; ``allow_nan`` names
    fields where NaN means "not measured" (the grip terms before the grasp)."""
    if lab != label(fields):
        raise MessageError("layout", f"layout {lab!r} != expected {label(fields)!r}")
    if len(data) != len(fields):
        raise MessageError("length", f"data has {len(data)} values, expected {len(fields)}")
    bad = ~np.isfinite(data)
    if bad.any():
        for i in np.flatnonzero(bad):
            if math.isnan(data[i]) and fields[i] in allow_nan:
                continue
            if fields[i] not in allow_inf or math.isnan(data[i]):
                raise MessageError("non_finite", f"{fields[i]} = {data[i]!r} is not finite")
    return data


def check_joint_arrays(got_names: Sequence[str], names: Sequence[str], *arrays) -> None:
    """Names equal to ``names`` and every array of that length, finite (MessageError otherwise)."""
    if list(got_names) != list(names):
        raise MessageError("names", f"joint names {list(got_names)} != expected {list(names)}")
    for a in arrays:
        if len(a) != len(names):
            raise MessageError("length", f"{len(a)} values for {len(names)} joints")
        if not np.isfinite(a).all():
            raise MessageError("non_finite", f"non-finite value in {a.tolist()}")


# --- markers


#: ``visualization_msgs/Marker`` type of each marker kind of ``dualarm_model.scene``.
MARKER_TYPES = {
    "line_strip": Marker.LINE_STRIP,
    "sphere_list": Marker.SPHERE_LIST,
    "cube": Marker.CUBE,
    "arrow": Marker.ARROW,
    "text": Marker.TEXT_VIEW_FACING,
}
MARKER_ACTIONS = {"add": Marker.ADD, "delete": Marker.DELETE}


def marker_array_msg(markers: Iterable, ns: int, frame_id: str) -> MarkerArray:
    """``visualization_msgs/MarkerArray`` of plain-data markers (``dualarm_model.scene.Marker``:
    ``ns``, ``id``, ``kind``, ``points``, ``position``, ``scale``, ``color``, ``text``,
    ``action``), every header stamped ``ns`` nanoseconds in ``frame_id``; identity orientation,
    lifetime 0 (a marker stays until the next message with its ns and id replaces it)."""
    stamp = time_msg(ns)
    out = MarkerArray()
    for m in markers:
        msg = Marker()
        msg.header.stamp = stamp
        msg.header.frame_id = frame_id
        msg.ns, msg.id = m.ns, int(m.id)
        msg.type, msg.action = MARKER_TYPES[m.kind], MARKER_ACTIONS[m.action]
        p = msg.pose.position
        p.x, p.y, p.z = (float(v) for v in m.position)
        msg.pose.orientation.w = 1.0
        msg.scale.x, msg.scale.y, msg.scale.z = (float(v) for v in m.scale)
        c = msg.color
        c.r, c.g, c.b, c.a = (float(v) for v in m.color)
        msg.points = [Point(x=float(x), y=float(y), z=float(z)) for x, y, z in m.points]
        msg.text = m.text
        out.markers.append(msg)
    return out


# --- sensor_msgs/JointState as raw CDR for fixed joint names (the 1 kHz hot path) ----------------
# Building and reading Python message objects costs tens of microseconds per message; a node that
# knows the joint names of a stream writes and reads the serialized bytes directly (rclpy
# publishes bytes as they are and hands raw subscriptions the bytes). XCDR1 little endian, what
# rmw_fastrtps writes; tests/msgs_util/test_joint_state_codec.py checks it against rclpy's own
# serializer both ways. (rclpy's serializer pads the end of a message and its alignment gaps with
# whatever its buffer held, so equal messages need not be equal bytes.)

_JS_FIELDS = ("position", "velocity", "effort")
_unpack_stamp = struct.Struct("<iI").unpack_from
_unpack_u32 = struct.Struct("<I").unpack_from


def _pad(b: bytearray, a: int) -> None:
    while (len(b) - 4) % a:
        b.append(0)


class JointStateCodec:
    """Serialized ``sensor_msgs/JointState`` messages with the names ``names`` (frame_id empty).

    :meth:`encode` gives the bytes of a message stamped ``ns`` (int) with ``position``,
    ``velocity``, ``effort`` (each None = empty, or one value per name); :meth:`decode` reads such
    bytes back -- stamp (ns) and the three fields as tuples of float -- and raises
    :class:`MessageError` (``cdr``, ``names``, ``length``, ``non_finite``) on anything else.
    """

    def __init__(self, names: Sequence[str]):
        self.names = tuple(names)
        n = self.n = len(self.names)
        b = bytearray(b"\x00\x01\x00\x00")  # CDR_LE encapsulation
        b += b"\0" * 8  # stamp: int32 sec, uint32 nanosec
        segs = []  # (offset, bytes) that must match in a message; padding is free

        def put(chunk: bytes) -> None:
            _pad(b, 4)
            segs.append((len(b), chunk))
            b.extend(chunk)

        def string(text: str) -> bytes:
            raw = text.encode("utf-8") + b"\0"
            return struct.pack("<I", len(raw)) + raw

        put(string(""))  # frame_id
        put(struct.pack("<I", n))  # the names
        for name in self.names:
            put(string(name))
        self._prefix = bytes(b)  # everything before the position sequence
        self._segments = tuple(segs)

    def encode(self, ns: int, position=None, velocity=None, effort=None) -> bytes:
        """The serialized message stamped ``ns``; omitted fields are empty."""
        b = bytearray(self._prefix)
        struct.pack_into("<iI", b, 4, int(ns // _NS), int(ns % _NS))
        for values in (position, velocity, effort):
            _pad(b, 4)
            if values is None:
                b += b"\0\0\0\0"
                continue
            a = np.ascontiguousarray(values, dtype="<f8")
            b += struct.pack("<I", a.size)
            if a.size:
                _pad(b, 8)
                b += a.tobytes()
        return bytes(b)

    def decode(
        self, buf, required: Sequence[str] = ("position", "velocity"), finite: bool = True
    ) -> tuple[int, tuple, tuple, tuple]:
        """(stamp ns, position, velocity, effort) of ``buf``. Each field holds one value per name
        or, unless it is ``required``, none; every value is finite (unless ``finite`` is False:
        then the caller judges them)."""
        p = self._prefix
        if len(buf) < len(p) or buf[0] != 0 or buf[1] != 1:
            return self._other(buf)
        for off, seg in self._segments:
            if buf[off : off + len(seg)] != seg:
                return self._other(buf)
        sec, nsec = _unpack_stamp(buf, 4)
        off = len(p)
        n = self.n
        out = []
        try:
            for f in _JS_FIELDS:
                off += (4 - (off - 4) % 4) % 4
                (m,) = _unpack_u32(buf, off)
                off += 4
                if m:
                    off += (8 - (off - 4) % 8) % 8
                    a = struct.unpack_from(f"<{m}d", buf, off)
                    off += 8 * m
                else:
                    a = ()
                if m != n and (m or f in required):
                    raise MessageError("length", f"{f} has {m} values, expected {n}")
                for x in a if finite else ():
                    if not isfinite(x):
                        raise MessageError("non_finite", f"{f} holds a non-finite value {list(a)}")
                out.append(a)
        except struct.error:
            raise MessageError("cdr", "truncated JointState") from None
        return sec * _NS + nsec, out[0], out[1], out[2]

    def _other(self, buf):
        """Not our exact layout: say why (names, or an encoding we do not read)."""
        _ns, names, _p, _v, _e = parse_joint_state_raw(buf)
        if tuple(names) != self.names:
            raise MessageError("names", f"joint names {names} != expected {list(self.names)}")
        raise MessageError("cdr", "a JointState with the expected names in an unexpected encoding")


class LabelledCodec:
    """Serialized labelled ``std_msgs/Float64MultiArray`` (layouts.py: one dimension, label = the
    field list, size = stride = len(fields), data_offset 0) for fixed ``fields``: :meth:`encode`
    gives the bytes of the vector ``values`` -- what :func:`labelled_msg` builds, without the
    Python message object (tests/msgs_util/test_joint_state_codec.py reads it back with rclpy)."""

    def __init__(self, fields: Sequence[str]):
        self.fields = tuple(fields)
        n = self.n = len(self.fields)
        b = bytearray(b"\x00\x01\x00\x00")  # CDR_LE encapsulation
        b += struct.pack("<I", 1)  # layout.dim: one dimension
        raw = label(self.fields).encode("utf-8") + b"\0"
        b += struct.pack("<I", len(raw)) + raw  # dim[0].label
        _pad(b, 4)
        b += struct.pack("<III", n, n, 0)  # size, stride; layout.data_offset
        b += struct.pack("<I", n)  # data: n doubles
        _pad(b, 8)
        self._prefix = bytes(b)

    def encode(self, values) -> bytes:
        """The serialized vector of ``values`` (len(fields) floats)."""
        if len(values) != self.n:
            raise ValueError(f"{len(values)} values for {self.n} fields {list(self.fields)}")
        return self._prefix + struct.pack(f"<{self.n}d", *values)
