"""MCAP message records with a CDR payload of fixed layout, built for many messages at once.

Every message the export writes has a layout fixed per topic (its strings — frame names, labels —
and array sizes do not change between messages), so a topic's messages are rows of one numpy
structured array: the MCAP record header (opcode, length, channel, sequence, log and publish time)
and the CDR (little-endian, ROS 2's ``CDR_LE`` encapsulation) payload, each field at its aligned
offset. Why not ``mcap_ros2.writer``: it serialises one Python dict at a time, 50 µs a message
on this machine under load, and ``mcap.writer.Writer.add_message`` alone costs 5-10 µs; the 40 s
paper run has ~280,000 messages (most of them event-triggered transmissions and ``/clock``),
which would take 3-15 s against a run of ~3 s. Filling the structured arrays costs well under
1 µs a message. ``tests/outputs/test_mcap_export.py`` decodes every record with two other
implementations (``rosbags``' typesys, ``mcap_ros2``'s decoder).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = [
    "RECORD_HEADER",
    "Layout",
    "clock",
    "float64_multi_array",
    "header",
    "odometry",
    "point_stamped",
    "pose_stamped",
    "tf_message",
    "uint64",
    "vector3_stamped",
    "wrench_stamped",
]

#: The MCAP Message record before its data: opcode u8, record length u64, channel id u16,
#: sequence u32, log time u64, publish time u64.
RECORD_HEADER = 31
_ENCAPSULATION = b"\x00\x01\x00\x00"  # CDR, little endian, no options


@dataclass
class Layout:
    """A message's CDR layout, written field by field; :meth:`dtype` gives the record's row type.

    Offsets in CDR are aligned from the start of the payload after the 4-byte encapsulation
    header; the payload itself starts at :data:`RECORD_HEADER` in the record.
    """

    names: list[str] = field(default_factory=list)
    formats: list[str] = field(default_factory=list)
    offsets: list[int] = field(default_factory=list)
    const: bytearray = field(default_factory=bytearray)  # the payload after the encapsulation header

    def _align(self, n: int) -> None:
        self.const.extend(b"\0" * (-len(self.const) % n))

    def _field(self, name: str, fmt: str, size: int, align: int, count: int = 1) -> None:
        self._align(align)
        self.names.append(name)
        self.formats.append(fmt if count == 1 else f"({count},){fmt}")
        self.offsets.append(RECORD_HEADER + len(_ENCAPSULATION) + len(self.const))
        self.const.extend(b"\0" * (size * count))

    def i32(self, name: str) -> None:
        """A varying ``int32`` field (4-byte aligned)."""
        self._field(name, "<i4", 4, 4)

    def u32(self, name: str) -> None:
        """A varying ``uint32`` field (4-byte aligned)."""
        self._field(name, "<u4", 4, 4)

    def u64(self, name: str) -> None:
        """A varying ``uint64`` field (8-byte aligned)."""
        self._field(name, "<u8", 8, 8)

    def f64(self, name: str, count: int = 1) -> None:
        """A varying ``float64`` field, or a fixed array of ``count`` of them (8-byte aligned)."""
        self._field(name, "<f8", 8, 8, count)

    def const_u32(self, value: int) -> None:
        """A constant ``uint32`` (a sequence length) written into the template."""
        self._align(4)
        self.const.extend(int(value).to_bytes(4, "little"))

    def const_f64(self, count: int, value: float = 0.0) -> None:
        """``count`` constant ``float64`` (a covariance the log does not have: zero)."""
        self._align(8)
        self.const.extend(np.full(count, value, "<f8").tobytes())

    def string(self, value: str) -> None:
        """A constant CDR string (length with the NUL, the bytes, the NUL): frame names and labels."""
        raw = value.encode() + b"\0"
        self.const_u32(len(raw))
        self.const.extend(raw)

    # ------------------------------------------------------------------
    @property
    def payload_size(self) -> int:
        """Bytes of the CDR payload, encapsulation header included."""
        return len(_ENCAPSULATION) + len(self.const)

    @property
    def size(self) -> int:
        """Bytes of one whole record."""
        return RECORD_HEADER + self.payload_size

    def dtype(self) -> np.dtype:
        """The structured row type of one whole record: the MCAP header fields, then each varying field at
        its offset."""
        names = ["op", "length", "channel", "sequence", "log_time", "publish_time", *self.names]
        formats = ["u1", "<u8", "<u2", "<u4", "<u8", "<u8", *self.formats]
        offsets = [0, 1, 9, 11, 15, 23, *self.offsets]
        return np.dtype({"names": names, "formats": formats, "offsets": offsets, "itemsize": self.size})

    def template(self, channel_id: int) -> np.ndarray:
        """One record with the constant bytes in place (the varying fields zero)."""
        row = np.zeros(self.size, np.uint8)
        row[0] = 0x05  # Message
        row[1:9] = np.frombuffer((self.size - 9).to_bytes(8, "little"), np.uint8)
        row[9:11] = np.frombuffer(int(channel_id).to_bytes(2, "little"), np.uint8)
        row[RECORD_HEADER:] = np.frombuffer(_ENCAPSULATION + bytes(self.const), np.uint8)
        return row


def header(lay: Layout, frame_id: str, prefix: str = "") -> None:
    """``std_msgs/Header``: fields ``<prefix>sec``, ``<prefix>nanosec``; the frame is constant."""
    lay.i32(f"{prefix}sec")
    lay.u32(f"{prefix}nanosec")
    lay.string(frame_id)


def pose_stamped(frame_id: str) -> Layout:
    """``geometry_msgs/PoseStamped``: ``position`` (3,), ``orientation`` (4,) x y z w."""
    lay = Layout()
    header(lay, frame_id)
    lay.f64("position", 3)
    lay.f64("orientation", 4)
    return lay


def odometry(frame_id: str, child_frame_id: str) -> Layout:
    """``nav_msgs/Odometry``: ``position``, ``orientation``, ``linear``, ``angular``; covariances zero."""
    lay = Layout()
    header(lay, frame_id)
    lay.string(child_frame_id)
    lay.f64("position", 3)
    lay.f64("orientation", 4)
    lay.const_f64(36)
    lay.f64("linear", 3)
    lay.f64("angular", 3)
    lay.const_f64(36)
    return lay


def wrench_stamped(frame_id: str) -> Layout:
    """``geometry_msgs/WrenchStamped``: ``force`` (3,) N, ``torque`` (3,) N m."""
    lay = Layout()
    header(lay, frame_id)
    lay.f64("force", 3)
    lay.f64("torque", 3)
    return lay


def tf_message(parent: str, children: list[str]) -> Layout:
    """``tf2_msgs/TFMessage`` of one transform per child: ``t<j>_sec`` … ``t<j>_rotation``."""
    lay = Layout()
    lay.const_u32(len(children))
    for j, child in enumerate(children):
        header(lay, parent, prefix=f"t{j}_")
        lay.string(child)
        lay.f64(f"t{j}_translation", 3)
        lay.f64(f"t{j}_rotation", 4)
    return lay


def clock() -> Layout:
    """``rosgraph_msgs/Clock``: ``sec``, ``nanosec`` of simulated time."""
    lay = Layout()
    lay.i32("sec")
    lay.u32("nanosec")
    return lay


def point_stamped(frame_id: str) -> Layout:
    """``geometry_msgs/PointStamped``: ``point`` (3,)."""
    lay = Layout()
    header(lay, frame_id)
    lay.f64("point", 3)
    return lay


def vector3_stamped(frame_id: str) -> Layout:
    """``geometry_msgs/Vector3Stamped``: ``vector`` (3,)."""
    lay = Layout()
    header(lay, frame_id)
    lay.f64("vector", 3)
    return lay


def uint64() -> Layout:
    """``std_msgs/UInt64``: ``data`` (the ``transmit/<loop>`` topics)."""
    lay = Layout()
    lay.u64("data")
    return lay


def float64_multi_array(label: str, size: int) -> Layout:
    """``std_msgs/Float64MultiArray`` of ``size`` values, one dimension named ``label``."""
    lay = Layout()
    lay.const_u32(1)  # one dimension
    lay.string(label)
    lay.const_u32(size)
    lay.const_u32(size)  # stride
    lay.const_u32(0)  # data_offset
    lay.const_u32(size)
    lay.f64("data", size)
    return lay
