"""Message definitions rosbags does not ship (marine_acoustic_msgs), and the type store auvpost reads with.

The definitions follow marine_acoustic_msgs 2.x field names, written for auvpost. The older
``acoustic_msgs`` package names are registered too, so logs from before the rename decode.
Definitions embedded in a log always win: AnyReader builds its own store from them.
"""

from __future__ import annotations

from functools import lru_cache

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
