"""Length-prefixed datagrams, read one at a time (Kongsberg .kmall and .all): a file is never loaded whole."""

from __future__ import annotations

import struct
from collections.abc import Iterator
from pathlib import Path

from auvpost.io.errors import IngestError


def datagrams(path: Path, *, length_counts_itself: bool, min_size: int) -> Iterator[tuple[int, bytes]]:
    """(byte offset, datagram bytes from its length field on) for every datagram of a file. The length field is
    the first 4 bytes, little-endian, and counts itself (.kmall) or only what follows it (.all)."""
    size = path.stat().st_size
    extra = 0 if length_counts_itself else 4
    with open(path, "rb") as f:
        offset = 0
        while offset < size:
            head = f.read(4)
            if len(head) < 4:
                raise _truncated(path, offset, size)
            length = struct.unpack("<I", head)[0] + extra
            if length < min_size:
                raise IngestError(f"{path} is damaged at byte {offset}: a datagram of {length} bytes is too short",
                                  hint="the file is not a Kongsberg datagram file or is corrupt; re-copy it from the logger")
            if offset + length > size:
                raise _truncated(path, offset, size)
            yield offset, head + f.read(length - 4)
            offset += length


def _truncated(path: Path, offset: int, size: int) -> IngestError:
    return IngestError(f"{path} is truncated: it ends inside the datagram at byte {offset} of {size}",
                       hint="the logging stopped mid-write or the copy is incomplete; re-copy the file from the logger")
