"""Message definitions rosbags does not ship (marine_acoustic_msgs), and the type store auvpost reads with.

The definitions follow marine_acoustic_msgs 2.x field names, written for auvpost. The older
``acoustic_msgs`` package names are registered too, so logs from before the rename decode.
Definitions embedded in a log always win: AnyReader builds its own store from them.
"""

from __future__ import annotations

import struct
from functools import lru_cache

import numpy as np
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

_DEFINITIONS = {
    "DetectionFlag": """
uint8 DETECT_OK=0
uint8 DETECT_BAD_SONAR=1
uint8 DETECT_BAD_OTHER=2
uint8 flag
""",
    "PingInfo": """
float32 frequency
float32 sound_speed
float32[] tx_beamwidths
float32[] rx_beamwidths
""",
    "SonarDetections": """
std_msgs/Header header
{pkg}/PingInfo ping_info
{pkg}/DetectionFlag[] flags
float32[] two_way_travel_times
float32[] tx_delays
float32[] intensities
float32[] tx_angles
float32[] rx_angles
""",
    "SonarImageData": """
uint8 DTYPE_UINT8=0
uint8 DTYPE_INT8=1
uint8 DTYPE_UINT16=2
uint8 DTYPE_INT16=3
uint8 DTYPE_UINT32=4
uint8 DTYPE_INT32=5
uint8 DTYPE_FLOAT32=8
bool is_bigendian
uint32 dtype
uint32 beam_count
uint8[] data
""",
    "ProjectedSonarImage": """
std_msgs/Header header
{pkg}/PingInfo ping_info
geometry_msgs/Vector3[] beam_directions
float32[] ranges
{pkg}/SonarImageData image
""",
    "RawSonarImage": """
std_msgs/Header header
{pkg}/PingInfo ping_info
float32 sample_rate
uint32 samples_per_beam
uint32 sample0
float32[] tx_delays
float32[] tx_angles
float32[] rx_angles
{pkg}/SonarImageData image
""",
}

SONAR_PACKAGES = ("marine_acoustic_msgs", "acoustic_msgs")


def marine_types() -> dict:
    """All bundled definitions, under both package names, as a rosbags types dict."""
    types: dict = {}
    for pkg in SONAR_PACKAGES:
        for name, text in _DEFINITIONS.items():
            types.update(get_types_from_msg(text.format(pkg=pkg), f"{pkg}/msg/{name}"))
    return types


def build_typestore(*, ros1: bool, extra: dict | None = None) -> Typestore:
    """A new type store: ROS 2 Humble's (or ROS 1 Noetic's, with tf2_msgs/TFMessage, which that store lacks)
    standard messages, the bundled sonar messages, and any extra types (a driver's own, for writing logs)."""
    store = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
    types = marine_types()
    if ros1:
        types.update(get_types_from_msg("geometry_msgs/TransformStamped[] transforms", "tf2_msgs/msg/TFMessage"))
    types.update(extra or {})
    store.register(types)
    return store


@lru_cache(maxsize=None)
def typestore() -> Typestore:
    """The store auvpost reads with (also the fallback for ROS 1 logs without definitions) and writes ROS 2 logs with."""
    return build_typestore(ros1=False)


@lru_cache(maxsize=None)
def typestore_ros1() -> Typestore:
    """The store auvpost writes ROS 1 bags with."""
    return build_typestore(ros1=True)


# ---- fast readers for the hot message types -----------------------------------------------------------------
# rosbags builds one Python object per nested message: for SonarDetections one per DetectionFlag (256 per ping, 85 %
# of its decoding time), for Odometry nine. These read the CDR bytes with struct and numpy instead (the flags as
# one uint8 array), and are used only where the log's own definition of the type and of every type inside it is
# the one auvpost knows.

_HEADER = ("std_msgs/msg/Header", "builtin_interfaces/msg/Time")
_ODOMETRY = ("nav_msgs/msg/Odometry", "geometry_msgs/msg/PoseWithCovariance", "geometry_msgs/msg/Pose",
             "geometry_msgs/msg/Point", "geometry_msgs/msg/Quaternion", "geometry_msgs/msg/TwistWithCovariance",
             "geometry_msgs/msg/Twist", "geometry_msgs/msg/Vector3", *_HEADER)


class _Fields:
    """Attribute access to a decoded message's fields, as rosbags' message classes give it."""

    def __init__(self, **fields: object) -> None:
        self.__dict__.update(fields)


def _align(pos: int, size: int) -> int:
    """CDR aligns a value to its size, counted from the end of the 4-byte encapsulation header."""
    return pos + (-(pos - 4) % size)


def _length(raw: bytes, pos: int) -> tuple[int, int]:
    """A sequence's (or string's) uint32 length at pos, and where its elements start."""
    pos = _align(pos, 4)
    return struct.unpack_from("<I", raw, pos)[0], pos + 4


def _f32_array(raw: bytes, pos: int) -> tuple[np.ndarray, int]:
    n, pos = _length(raw, pos)
    return np.frombuffer(raw, np.float32, n, pos), pos + 4 * n


def _string(raw: bytes, pos: int) -> tuple[str, int]:
    n, pos = _length(raw, pos)  # n counts the terminating NUL
    return raw[pos:pos + n - 1].decode(), pos + n


def _header(raw: bytes) -> tuple[_Fields, int]:
    sec, nanosec = struct.unpack_from("<iI", raw, 4)
    frame_id, pos = _string(raw, 12)
    return _Fields(stamp=_Fields(sec=sec, nanosec=nanosec), frame_id=frame_id), pos


def _read_odometry(raw: bytes) -> _Fields:
    """A little-endian CDR Odometry message."""
    header, pos = _header(raw)
    child_frame_id, pos = _string(raw, pos)
    pos = _align(pos, 8)
    v = struct.unpack_from("<7d", raw, pos)
    pose = _Fields(position=_Fields(x=v[0], y=v[1], z=v[2]), orientation=_Fields(x=v[3], y=v[4], z=v[5], w=v[6]))
    covariance = np.frombuffer(raw, np.float64, 36, pos + 56)
    pos += 56 + 288
    w = struct.unpack_from("<6d", raw, pos)
    twist = _Fields(linear=_Fields(x=w[0], y=w[1], z=w[2]), angular=_Fields(x=w[3], y=w[4], z=w[5]))
    return _Fields(header=header, child_frame_id=child_frame_id, pose=_Fields(pose=pose, covariance=covariance),
                   twist=_Fields(twist=twist, covariance=np.frombuffer(raw, np.float64, 36, pos + 48)))


def _read_sonar_detections(raw: bytes) -> _Fields:
    """A little-endian CDR SonarDetections message; flags as a uint8 array of their `flag` values."""
    header, pos = _header(raw)
    pos = _align(pos, 4)
    frequency, sound_speed = struct.unpack_from("<ff", raw, pos)
    tx_beamwidths, pos = _f32_array(raw, pos + 8)
    rx_beamwidths, pos = _f32_array(raw, pos)
    n_flags, pos = _length(raw, pos)
    flags = np.frombuffer(raw, np.uint8, n_flags, pos)
    pos += n_flags
    arrays = {}
    for name in ("two_way_travel_times", "tx_delays", "intensities", "tx_angles", "rx_angles"):
        arrays[name], pos = _f32_array(raw, pos)
    ping_info = _Fields(frequency=frequency, sound_speed=sound_speed, tx_beamwidths=tx_beamwidths,
                        rx_beamwidths=rx_beamwidths)
    return _Fields(header=header, ping_info=ping_info, flags=flags, **arrays)


def fast_reader(store: Typestore, msgtype: str):
    """A function raw CDR bytes → message for msgtype, faster than the store's, or None where there is none or the
    store (the log's own definitions) defines the type or a type inside it otherwise than auvpost does."""
    pkg, _, name = msgtype.partition("/msg/")
    if msgtype == "nav_msgs/msg/Odometry":
        read, types = _read_odometry, _ODOMETRY
    elif name == "SonarDetections" and pkg in SONAR_PACKAGES:
        read, types = _read_sonar_detections, (msgtype, f"{pkg}/msg/PingInfo", f"{pkg}/msg/DetectionFlag", *_HEADER)
    else:
        return None
    ours = typestore()
    if any(store.fielddefs.get(t) != ours.fielddefs.get(t) for t in types):
        return None

    def little_endian(raw: bytes):
        if raw[1] != 1:  # big-endian CDR: the store's reader
            return store.deserialize_cdr(raw, msgtype)
        return read(raw)

    return little_endian
