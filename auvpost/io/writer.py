"""Writing dive logs in the three formats auvpost reads; used by the simulator and by the tests."""

from __future__ import annotations

import shutil
from enum import StrEnum
from pathlib import Path

from rosbags.rosbag1 import Writer as Writer1
from rosbags.rosbag2 import StoragePlugin
from rosbags.rosbag2 import Writer as Writer2

from auvpost.io.errors import IngestError
from auvpost.io.msgs import build_typestore, typestore, typestore_ros1


class LogFormat(StrEnum):
    MCAP = "mcap"  # a single .mcap file (ROS 2)
    DB3 = "db3"  # a ROS 2 bag folder with a SQLite store
    BAG = "bag"  # a ROS 1 bag

    def log_name(self, stem: str = "dive") -> str:
        return {LogFormat.MCAP: f"{stem}.mcap", LogFormat.DB3: stem, LogFormat.BAG: f"{stem}.bag"}[self]


class LogWriter:
    """Writes messages built from the type store's classes; ``msg(type, **fields)`` builds one.

    The log is written under a temporary name and renamed on a clean close, so a crash leaves no half log.
    """

    def __init__(self, path: Path, fmt: LogFormat, *, types: dict | None = None) -> None:
        """types: message definitions beyond the standard and sonar ones (a driver's own), written into the log."""
        self.path = Path(path)
        self.fmt = fmt
        if self.path.exists():
            raise IngestError(f"{self.path} exists already", hint="choose another output or remove it")
        self._tmp = self.path.with_name(f".{self.path.name}.partial")
        if self._tmp.exists():
            shutil.rmtree(self._tmp) if self._tmp.is_dir() else self._tmp.unlink()
        if types:
            self.store = build_typestore(ros1=fmt is LogFormat.BAG, extra=types)
        else:
            self.store = typestore_ros1() if fmt is LogFormat.BAG else typestore()
        if fmt is LogFormat.BAG:
            self._writer = Writer1(self._tmp)
        else:
            plugin = StoragePlugin.MCAP if fmt is LogFormat.MCAP else StoragePlugin.SQLITE3
            self._writer = Writer2(self._tmp, version=9, storage_plugin=plugin)
        self._conns: dict[str, object] = {}

    def __enter__(self) -> LogWriter:
        self._writer.open()
        return self

    def __exit__(self, exc_type: object, *rest: object) -> None:
        self._writer.close()
        if exc_type is not None:
            shutil.rmtree(self._tmp, ignore_errors=True) if self._tmp.is_dir() else self._tmp.unlink(missing_ok=True)
            return
        if self.fmt is LogFormat.MCAP:  # rosbags writes a folder; keep its one .mcap file
            (inner,) = self._tmp.glob("*.mcap")
            inner.rename(self.path)
            shutil.rmtree(self._tmp)
        else:
            self._tmp.rename(self.path)

    def msg(self, msgtype: str, **fields: object) -> object:
        """An instance of a message class of the type store (ROS 1 or ROS 2, as the format needs)."""
        return self.store.types[msgtype](**fields)

    def time(self, t: float) -> object:
        sec, nanosec = divmod(int(round(t * 1e9)), 1_000_000_000)
        return self.msg("builtin_interfaces/msg/Time", sec=sec, nanosec=nanosec)

    def header(self, t: float, frame_id: str, seq: int = 0) -> object:
        if self.fmt is LogFormat.BAG:
            return self.msg("std_msgs/msg/Header", seq=seq, stamp=self.time(t), frame_id=frame_id)
        return self.msg("std_msgs/msg/Header", stamp=self.time(t), frame_id=frame_id)

    def write(self, topic: str, msgtype: str, t_record: float, message: object) -> None:
        conn = self._conns.get(topic)
        if conn is None:
            conn = self._conns[topic] = self._writer.add_connection(topic, msgtype, typestore=self.store)
        ts = int(round(t_record * 1e9))
        if self.fmt is LogFormat.BAG:
            self._writer.write(conn, ts, self.store.serialize_ros1(message, msgtype))
        else:
            self._writer.write(conn, ts, self.store.serialize_cdr(message, msgtype))
