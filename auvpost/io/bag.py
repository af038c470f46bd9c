"""One streaming reader over rosbags' AnyReader for ROS 1 .bag, ROS 2 .db3 / folders and .mcap dive logs."""

from __future__ import annotations

import contextlib
import functools
import logging
import re
from collections import deque
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

import cv2
import numpy as np
from rosbags.highlevel import AnyReader
from rosbags.image import ImageError

from auvpost.geometry import quat_to_matrix
from auvpost.io import custom, decode
from auvpost.io.errors import IngestError
from auvpost.io.msgs import fast_reader, typestore
from auvpost.io.nav import GapPolicy, NavTrack
from auvpost.io.records import CameraCalibration, NavSample, Role, SidescanPing, SonarPing, StereoFrame, TopicInfo
from auvpost.io.tf import TfTree

log = logging.getLogger("auvpost")

_AUX_HINT = re.compile(r"dead_?reckon|dvl|usbl|lbl|fix|raw|gps|gnss|ins_raw", re.I)
_DEAD_RECKONING = re.compile(r"dead_?reckon", re.I)
_LOG_SUFFIXES = (".bag", ".mcap", ".db3")


@contextlib.contextmanager
def malformed(topic: str, record_ns: int) -> Iterator[None]:
    """A message whose content cannot be decoded (empty, short or inconsistent arrays) as one IngestError."""
    try:
        yield
    except (ValueError, IndexError, KeyError, TypeError, AttributeError, ImageError, cv2.error) as err:
        raise IngestError(f"topic {topic}: the message recorded at {record_ns / 1e9:.3f} s is malformed: {err}",
                          hint="drop the topic or the message (e.g. with rosbags-convert), or name another with --sonar-topic") from None


@dataclass
class TopicSelection:
    """Topic names chosen by the user; None lets auvpost find the topic by its message type."""

    nav: str | None = None
    sonar: str | None = None
    left: str | None = None
    right: str | None = None
    left_info: str | None = None
    right_info: str | None = None


@dataclass
class ReadOptions:
    """How messages are interpreted while reading (the ingest section of the config)."""

    sonar_convention: decode.SonarConvention = decode.SonarConvention.Z_BORESIGHT
    sonar_max_range: float = 200.0  # m: returns beyond are invalid
    returns: decode.ReturnDetector = field(default_factory=decode.ReturnDetector)  # along imaging-sonar beams
    clouds: dict[str, decode.CloudReading] = field(default_factory=dict)  # topic → how its point clouds are read
    custom: list[custom.CustomTopic] = field(default_factory=list)  # driver-specific topics, by declaration
    max_nav_gap: float = 2.0  # s: longest navigation gap an interpolation may bridge
    stereo_tolerance: float = 0.005  # s: largest left/right stamp difference of a stereo pair
    body_frame: str = "base_link"  # the frame the navigation poses are of (REP-105)
    crs: str | None = None  # projected CRS geographic positions are placed in (e.g. EPSG:32631); None: their UTM zone
    origin: list[float] | None = None  # lon, lat (deg) of the world frame's origin: places a ROS log's ENU frame on
    #                                    the Earth; None: a survey file's first position to the whole metre
    topics: TopicSelection = field(default_factory=TopicSelection)


def declared_grid(options: ReadOptions):
    """The local grid of a declared origin (ingest.origin, in ingest.crs or its UTM zone), or None."""
    from auvpost.io.geo import LocalGrid

    if options.origin is None:
        return None
    if len(options.origin) != 2:
        raise IngestError(f"ingest.origin is {options.origin}", hint="give it as [longitude, latitude] in degrees")
    return LocalGrid.at(*options.origin, crs=options.crs, rounded=False)


def find_log(path: Path) -> Path:
    """The log file or ROS 2 folder at path, or inside a dive folder (dive.mcap, dive.bag, dive.db3, dive/)."""
    path = Path(path)
    if not path.exists():
        raise IngestError(f"{path} does not exist", hint="give a .bag, .mcap, .db3, a ROS 2 bag folder or a dive folder")
    if path.is_file():
        if path.suffix not in _LOG_SUFFIXES:
            raise IngestError(f"{path} is not a dive log (expected .bag, .mcap or .db3)")
        return path
    if (path / "metadata.yaml").exists():
        return path
    for name in ("dive.mcap", "dive.bag", "dive.db3", "dive"):
        cand = path / name
        if cand.exists() and (cand.is_file() or (cand / "metadata.yaml").exists()):
            return cand
    logs = sorted(p for p in path.iterdir() if p.suffix in _LOG_SUFFIXES)
    if len(logs) == 1:
        return logs[0]
    raise IngestError(f"no dive log found in folder {path}", hint="expected dive.mcap, dive.bag, dive.db3 or dive/")


def _assign_roles(conns: Sequence, selection: TopicSelection, declared: dict[str, custom.CustomTopic]) -> dict[str, Role]:
    """Role of every topic: by message type and name, user overrides first, then declared topics."""
    roles: dict[str, Role] = {}
    nav_candidates, cameras = [], []
    for c in conns:
        t = c.msgtype
        if t in decode.NAV_TYPES:
            nav_candidates.append(c.topic)
            roles[c.topic] = Role.NAVIGATION_AUX
        elif t in decode.SONAR_TYPES:
            roles[c.topic] = Role.SONAR
        elif t in decode.IMAGE_TYPES:
            name = c.topic.lower()
            roles[c.topic] = Role.STEREO_LEFT if "left" in name else Role.STEREO_RIGHT if "right" in name else Role.OTHER
            if roles[c.topic] is Role.OTHER:
                cameras.append(c.topic)
        elif t == decode.CAMERA_INFO_TYPE:
            roles[c.topic] = Role.CAMERA_INFO
        elif t == decode.TF_TYPE:
            roles[c.topic] = Role.TF
        elif t == decode.IMU_TYPE:
            roles[c.topic] = Role.IMU
        elif t in decode.DEPTH_TYPES:
            roles[c.topic] = Role.DEPTH
        elif t in decode.FIX_TYPES:
            roles[c.topic] = Role.POSITION_FIX
        else:
            roles[c.topic] = Role.OTHER
    if cameras and Role.STEREO_LEFT not in roles.values():  # one camera, not a pair: it is the primary (left) one
        roles[sorted(cameras, key=lambda n: ("compressed" not in n, n))[0]] = Role.STEREO_LEFT
    if selection.nav is None and nav_candidates:
        ranked = sorted(nav_candidates, key=lambda n: (bool(_AUX_HINT.search(n)), n))
        roles[ranked[0]] = Role.NAVIGATION
    kind_role = {custom.CustomKind.PROFILE: Role.SONAR, custom.CustomKind.NAV: Role.NAVIGATION,
                 custom.CustomKind.SIDESCAN: Role.SIDESCAN}
    overrides = {topic: kind_role[spec.kind] for topic, spec in declared.items()}
    overrides.update({
        selection.nav: Role.NAVIGATION, selection.sonar: Role.SONAR,
        selection.left: Role.STEREO_LEFT, selection.right: Role.STEREO_RIGHT,
    })
    for topic, role in overrides.items():
        if topic is None:
            continue
        if topic not in roles:
            raise IngestError(f"topic {topic} is not in the log", hint=f"topics are: {', '.join(sorted(roles))}")
        for other, r in roles.items():
            if r is role and other != topic:
                roles[other] = Role.NAVIGATION_AUX if role is Role.NAVIGATION else Role.OTHER
        roles[topic] = role
    return roles


class DiveLog:
    """An open dive log. Use as a context manager; every accessor streams, none loads the log whole."""

    def __init__(self, path: Path, *, options: ReadOptions | None = None) -> None:
        self.path = find_log(Path(path))
        self.options = options or ReadOptions()
        self._reader: AnyReader | None = None
        self._georef: object = False  # not looked up yet

    def __enter__(self) -> DiveLog:
        try:
            self._reader = AnyReader([self.path], default_typestore=typestore())
            self._reader.open()
        except Exception as err:  # rosbags raises many kinds for damaged files
            broken_defs = "md5" in str(err).lower() or "definition" in str(err).lower()
            raise IngestError(
                f"cannot open log {self.path}: {err}".rstrip(),
                hint="its message definitions are missing or do not match their types; re-record or re-index it"
                if broken_defs else "the file may be truncated or not a ROS log; re-copy it from the vehicle",
            ) from err
        self._conns = []
        for c in self._reader.connections:
            if c.msgtype not in self._reader.typestore.fielddefs:
                log.warning("skipping topic %s: unknown message type %s (no definition in the log)", c.topic, c.msgtype)
                continue
            self._conns.append(c)
        if not self._conns:
            raise IngestError(f"log {self.path} has no readable topics", hint="the log is empty or all its types are unknown")
        self.declared = self._declarations()
        self.roles = _assign_roles(self._conns, self.options.topics, self.declared)
        return self

    def _declarations(self) -> dict[str, custom.CustomTopic]:
        """ingest.custom by topic, each checked against its type's definition in the log."""
        types = {c.topic: c.msgtype for c in self._conns}
        every = {c.topic: c.msgtype for c in self._reader.connections}
        out = {}
        for spec in self.options.custom:
            if spec.topic not in every:
                raise IngestError(f"ingest.custom: topic {spec.topic} is not in {self.path}",
                                  hint=f"topics are: {', '.join(sorted(every))}")
            if spec.topic not in types:
                raise IngestError(f"ingest.custom: topic {spec.topic} has type {every[spec.topic]}, whose definition "
                                  "the log does not carry", hint="re-record it with the definitions (MCAP, ROS 1 bag)")
            custom.check(spec, types[spec.topic], self._reader.typestore.fielddefs)
            out[spec.topic] = spec
        return out

    def __exit__(self, *exc: object) -> None:
        if self._reader is not None:
            self._reader.close()
            self._reader = None

    @property
    def reader(self) -> AnyReader:
        if self._reader is None:
            raise RuntimeError("DiveLog used outside its with-block")
        return self._reader

    @property
    def start_time(self) -> float:
        return self.reader.start_time * 1e-9

    @property
    def end_time(self) -> float:
        return self.reader.end_time * 1e-9

    def topics(self) -> list[TopicInfo]:
        """Every readable topic with its type, message count and role."""
        counts: dict[str, int] = {}
        types: dict[str, str] = {}
        for c in self._conns:
            counts[c.topic] = counts.get(c.topic, 0) + c.msgcount
            types[c.topic] = c.msgtype
        return [TopicInfo(name=t, msgtype=types[t], count=counts[t], role=self.roles[t]) for t in sorted(counts)]

    def topic_for(self, role: Role, *, required: bool = True) -> str | None:
        """The topic of a role (of several sonars, a bathymetric one before an imaging sonar's images)."""
        names = sorted((t for t, r in self.roles.items() if r is role),
                       key=lambda t: (role is Role.SONAR and self.msgtype(t) in decode.IMAGING_SONAR_TYPES, t))
        if names:
            return names[0]
        if required:
            flag = {Role.NAVIGATION: "--nav-topic", Role.SONAR: "--sonar-topic", Role.STEREO_LEFT: "--left-topic",
                    Role.STEREO_RIGHT: "--right-topic"}.get(role, "the config")
            if role is Role.SIDESCAN:
                raise IngestError(f"no side-scan topic declared for {self.path}",
                                  hint="declare it in ingest.custom with kind: sidescan (port, starboard, range; "
                                       "docs/sidescan.md); `auvpost info` suggests the entry")
            unknown = [t for t, r in sorted(self.roles.items()) if r is Role.OTHER and self.msgtype(t) not in typestore().fielddefs]
            hint = f"name it with {flag}"
            if unknown and role in (Role.SONAR, Role.NAVIGATION):
                hint += (f"; or, if it is {unknown[0]} ({self.msgtype(unknown[0])}), declare it in ingest.custom "
                         f"(`auvpost info {self.path}` shows its fields and the mapping it suggests)")
            raise IngestError(f"no {role.value} topic in {self.path}", hint=hint)
        return None

    def msgtype(self, topic: str) -> str:
        return next(c.msgtype for c in self._conns if c.topic == topic)

    def topics_with(self, role: Role) -> list[str]:
        return sorted(t for t, r in self.roles.items() if r is role)

    def messages(self, topics: Sequence[str], *, start: float | None = None, stop: float | None = None) -> Iterator[tuple[str, str, int, object]]:
        """(topic, msgtype, record time ns, message) in record order, deserialised one at a time."""
        conns = [c for c in self._conns if c.topic in set(topics)]
        if not conns:  # AnyReader reads every topic when given none
            return
        reader = self.reader
        kwargs = {}
        if start is not None:
            kwargs["start"] = int(start * 1e9)
        if stop is not None:
            kwargs["stop"] = int(stop * 1e9)
        readers = {}
        for c in conns:
            fast = fast_reader(reader.typestore, c.msgtype) if reader.is2 else None
            readers[c.msgtype] = fast or functools.partial(reader.deserialize, typ=c.msgtype)
        try:
            for conn, ts, raw in reader.messages(connections=conns, **kwargs):
                yield conn.topic, conn.msgtype, ts, readers[conn.msgtype](raw)
        except IngestError:
            raise
        except Exception as err:
            raise IngestError(
                f"log {self.path} is damaged while reading {', '.join(topics)}: {err}",
                hint="the file may be truncated; re-copy it from the vehicle",
            ) from err

    def raw_messages(self, topics: Sequence[str]) -> Iterator[tuple[object, int, bytes]]:
        """(connection, record time ns, raw bytes) without deserialising: for statistics over big logs."""
        conns = [c for c in self._conns if c.topic in set(topics)]
        if not conns:
            return
        try:
            yield from self.reader.messages(connections=conns)
        except Exception as err:
            raise IngestError(f"log {self.path} is damaged: {err}", hint="the file may be truncated; re-copy it") from err

    # ---- decoded streams -------------------------------------------------------------------------------------

    def navigation(self, *, start: float | None = None, stop: float | None = None,
                   topic: str | None = None) -> Iterator[NavSample]:
        """The navigation topic's samples (or another navigation topic's: `topic`)."""
        topic = topic or self.topic_for(Role.NAVIGATION)
        spec = self.declared.get(topic)
        for _, msgtype, ts, msg in self.messages([topic], start=start, stop=stop):
            with malformed(topic, ts):
                sample = custom.navigation(msg, spec) if spec else decode.navigation(msg, msgtype)
            yield sample

    def nav_track(self) -> NavTrack:
        """The whole navigation track (small: a few floats per sample), for interpolation at sensor times."""
        return NavTrack.from_samples(self.navigation(), max_gap=self.options.max_nav_gap)

    def dead_reckoning_track(self) -> NavTrack | None:
        """The vehicle's dead reckoning (INS/DVL, no position fixes: it drifts, but smoothly, without the jumps a
        USBL fix makes in the filtered navigation), when the log has it on a topic named so; else None."""
        topics = [t for t in self.topics_with(Role.NAVIGATION_AUX) if _DEAD_RECKONING.search(t)]
        if not topics:
            return None
        return NavTrack.from_samples(self.navigation(topic=topics[0]), max_gap=self.options.max_nav_gap)

    def sonar(self, *, start: float | None = None, stop: float | None = None) -> Iterator[SonarPing]:
        topic = self.options.topics.sonar or self.topic_for(Role.SONAR)
        msgtype = self.msgtype(topic)
        spec = self.declared.get(topic)
        if msgtype not in decode.SONAR_TYPES and spec is None:
            raise IngestError(
                f"topic {topic} has type {msgtype}, which auvpost cannot decode as sonar",
                hint=f"supported: {', '.join(decode.SONAR_TYPES)}; a driver's own type can be declared in ingest.custom",
            )
        opts = self.options
        for _, mtype, ts, msg in self.messages([topic], start=start, stop=stop):
            with malformed(topic, ts):
                if spec is not None:
                    ping = custom.profile(msg, spec, opts.returns, max_range=opts.sonar_max_range)
                else:
                    ping = decode.sonar(msg, mtype, convention=opts.sonar_convention, max_range=opts.sonar_max_range,
                                        detector=opts.returns, cloud=opts.clouds.get(topic, decode.CloudReading.AUTO))
            yield ping

    def sidescan(self) -> Iterator[SidescanPing]:
        """The declared side-scan topic's pings, each placed by the navigation at its stamp (the transducer's lever
        arm from TF where the tree has its frame) in longitude / latitude with its true heading, as a payload's own
        file has them; no fix (NaN) outside the navigation. Needs the log's frame on the Earth (georef)."""
        topic = self.topic_for(Role.SIDESCAN)
        spec = self.declared[topic]
        grid = self.georef
        if grid is None:
            raise IngestError(f"{self.path}: nothing places the log's world frame on the Earth, so its side-scan "
                              "cannot be mosaicked", hint="declare ingest.origin: [lon, lat] in the dive's auvpost.yaml")
        track = self.nav_track()
        tree, lever = self.tf_tree(), {}
        for i, (_, _, ts, msg) in enumerate(self.messages([topic])):
            with malformed(topic, ts):
                ping = custom.sidescan(msg, spec, i)
                frame = spec.frame_id or msg.header.frame_id
            if frame not in lever:
                try:
                    lever[frame] = tree.lookup(self.options.body_frame, frame)[:3, 3]
                except IngestError:
                    log.warning("side-scan frame %s has no transform to %s: placed at the body origin", frame,
                                self.options.body_frame)
                    lever[frame] = np.zeros(3)
            pos, quat, ok = track.interpolate(np.array([ping.t]), policy=GapPolicy.SKIP)
            if not ok[0]:
                yield ping
                continue
            r = quat_to_matrix(quat[0])
            p = pos[0] + r @ lever[frame]
            e, n = grid.origin[0] + p[0], grid.origin[1] + p[1]
            lon, lat = grid.to_geographic(e, n)
            heading = grid.true_heading(e, n, np.rad2deg(np.arctan2(r[0, 0], r[1, 0])))
            yield replace(ping, x=float(lon), y=float(lat), heading=float(heading) % 360.0, depth=float(-p[2]))

    @property
    def georef(self):
        """Where the log's world frame lies on the Earth (a LocalGrid), or None: the declared ingest.origin, else
        from the GNSS fixes (NavSatFix, at the surface) against the navigation at their times — the origin is the
        median of projected fix minus navigation position."""
        if self._georef is False:
            self._georef = declared_grid(self.options) or self._grid_from_fixes()
        return self._georef

    def _grid_from_fixes(self):
        from auvpost.io.geo import LocalGrid

        fix_topics = self.topics_with(Role.POSITION_FIX)
        if not fix_topics or self.topic_for(Role.NAVIGATION, required=False) is None:
            return None
        fixes = []
        for topic, _, ts, msg in self.messages(fix_topics[:1]):
            with malformed(topic, ts):
                fix = decode.position_fix(msg)
            if fix is not None:
                fixes.append(fix)
        if not fixes:
            return None
        t, lon, lat = np.array(fixes).T
        pos, _, ok = self.nav_track().interpolate(t, policy=GapPolicy.SKIP)
        if not ok.any():
            return None
        grid = LocalGrid.at(float(lon[ok][0]), float(lat[ok][0]), crs=self.options.crs, rounded=False)
        e, n = grid.to_map(lon[ok], lat[ok])
        origin = np.median(np.column_stack([e, n]) - pos[ok, :2], axis=0)
        origin_lon, origin_lat = grid.to_geographic(origin[0], origin[1])
        return LocalGrid.at(float(origin_lon), float(origin_lat), crs=self.options.crs, rounded=False)

    def tf_tree(self) -> TfTree:
        tree = TfTree()
        topics = self.topics_with(Role.TF)
        for topic, _, ts, msg in self.messages(topics):
            with malformed(topic, ts):
                transforms = decode.transforms(msg, static=topic.rstrip("/").endswith("tf_static"))
            for tf in transforms:
                tree.add(tf)
        return tree

    def _info_topic(self, image_topic: str, explicit: str | None) -> str | None:
        """The CameraInfo beside an image topic: the one whose namespace is the longest prefix of the image's
        (/stereo/left/camera_info for /stereo/left/image_raw/compressed)."""
        if explicit:
            return explicit
        best = None
        for info in self.topics_with(Role.CAMERA_INFO):
            ns = info.rsplit("/", 1)[0] + "/"
            if image_topic.startswith(ns) and (best is None or len(ns) > len(best.rsplit("/", 1)[0]) + 1):
                best = info
        return best

    def calibrations(self) -> tuple[CameraCalibration | None, CameraCalibration | None]:
        """The first CameraInfo of each side (calibrations are constant through a dive)."""
        sel = self.options.topics
        left = self._info_topic(self.topic_for(Role.STEREO_LEFT), sel.left_info)
        right_topic = self.topic_for(Role.STEREO_RIGHT, required=False)
        right = self._info_topic(right_topic, sel.right_info) if right_topic else None
        found: dict[str, CameraCalibration] = {}
        wanted = [t for t in (left, right) if t]
        for topic, _, ts, msg in self.messages(wanted):
            with malformed(topic, ts):
                found.setdefault(topic, decode.camera_info(msg))
            if len(found) == len(set(wanted)):
                break
        return found.get(left), found.get(right)

    @property
    def is_stereo(self) -> bool:
        """Whether the log has a stereo pair (a right camera beside the primary one), not a single camera."""
        return self.topic_for(Role.STEREO_RIGHT, required=False) is not None

    def stereo_rig(self) -> tuple[CameraCalibration, CameraCalibration | None, np.ndarray, np.ndarray | None]:
        """The cameras' calibrations and mounts (body ← left camera, body ← right camera, 4 × 4, from TF); the right
        ones are None for a single camera."""
        left, right = self.calibrations()
        if left is None or (self.is_stereo and right is None):
            raise IngestError(f"{self.path} has no camera calibration (CameraInfo)", hint="check the camera_info topics")
        tf = self.tf_tree()
        body = self.options.body_frame
        return left, right, tf.lookup(body, left.frame_id), tf.lookup(body, right.frame_id) if right is not None else None

    def stereo(self, *, start: float | None = None, stop: float | None = None) -> Iterator[StereoFrame]:
        """Left/right images paired by header stamp within the tolerance (unpaired images are dropped); a single
        camera's images with right None."""
        left_topic = self.topic_for(Role.STEREO_LEFT)
        left_cal, right_cal = self.calibrations()
        if not self.is_stereo:
            for topic, _, ts, msg in self.messages([left_topic], start=start, stop=stop):
                with malformed(topic, ts):
                    yield StereoFrame(t=decode.stamp(msg), left=decode.image(msg), right=None, left_calibration=left_cal,
                                      right_calibration=None, dt=0.0)
            return
        right_topic = self.topic_for(Role.STEREO_RIGHT)
        tol = self.options.stereo_tolerance
        pending: dict[str, deque] = {left_topic: deque(), right_topic: deque()}
        for topic, _, ts, msg in self.messages([left_topic, right_topic], start=start, stop=stop):
            with malformed(topic, ts):
                t = decode.stamp(msg)
            other = right_topic if topic == left_topic else left_topic
            queue = pending[other]
            while queue and queue[0][0] < t - tol:
                queue.popleft()
            if queue and abs(queue[0][0] - t) <= tol:
                t_other, msg_other = queue.popleft()
                lmsg, rmsg, tl, tr = (msg, msg_other, t, t_other) if topic == left_topic else (msg_other, msg, t_other, t)
                with malformed(f"{left_topic} / {right_topic}", ts):
                    left, right = decode.image(lmsg), decode.image(rmsg)
                yield StereoFrame(t=tl, left=left, right=right, left_calibration=left_cal, right_calibration=right_cal,
                                  dt=tr - tl)
            else:
                pending[topic].append((t, msg))
                if len(pending[topic]) > 8:  # the other side lost frames: bound the buffer
                    pending[topic].popleft()
