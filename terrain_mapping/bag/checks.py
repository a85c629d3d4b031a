"""Checking a bag: every chunk's CRC, the summary's CRC and the MCAP record structure (:func:`check_bag`).

:class:`BagCheck` is what was found: the damaged parts (:class:`BagDamage`, each chunk named by its topics
and times) and how much could be verified. Bags written without CRCs (rosbags' own writer,
``bags/jacksboro_small``) are checked for structure only. The file is read through an mmap, block by
block, never whole into memory.

ROS-free: rosbags only.
"""

from __future__ import annotations

import dataclasses
import logging
import mmap
import os
import struct
from binascii import crc32
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from rosbags.rosbag2.storage_mcap import DECOMPRESSORS

from terrain_mapping.bag import mcap_records as records

__all__ = ["BagCheck", "BagDamage", "check_bag"]

log = logging.getLogger(__name__)

#: Bytes of a bag checked per CRC step (each a copy out of the file's mmap).
_CRC_BLOCK = 16 << 20


@dataclass(frozen=True)
class BagDamage:
    """One damaged part of a bag: a chunk (its topics, times and offset) or the bag's index."""

    file: Path
    what: str
    topics: tuple[str, ...] = ()
    start_ns: int = 0
    end_ns: int = 0
    chunk_offset: int | None = None
    messages: int = 0

    def describe(self, bag_start_ns: int) -> str:
        """One line: what is damaged, which topic(s), at what time."""
        if self.chunk_offset is None:
            return f"{self.what} ({self.file.name})"
        when = datetime.fromtimestamp(self.start_ns / 1e9, tz=UTC).strftime("%Y-%m-%d %H:%M:%S.%f")[:-3]
        rel = (self.start_ns - bag_start_ns) / 1e9
        span = f"{rel:.3f} s" if self.end_ns == self.start_ns else (
            f"{rel:.3f}–{(self.end_ns - bag_start_ns) / 1e9:.3f} s")
        topics = ", ".join(self.topics) or "unknown topic"
        count = f"{self.messages} message{'s' if self.messages != 1 else ''}"
        return f"{topics} at {span} into the recording ({when} UTC; {count}): {self.what}"


@dataclass(frozen=True)
class BagCheck:
    """What :func:`check_bag` found: the damage, and how much could be verified."""

    path: Path
    damage: tuple[BagDamage, ...] = ()
    chunks_checked: int = 0
    chunks_without_crc: int = 0
    start_ns: int = 0
    notes: tuple[str, ...] = field(default=())

    @property
    def ok(self) -> bool:
        return not self.damage

    @property
    def skippable(self) -> bool:
        """Whether reading around the damage is possible (only chunks are damaged, the index is sound)."""
        return all(d.chunk_offset is not None for d in self.damage)

    def describe(self) -> str:
        """A message naming every damaged part (at most 10, then a count)."""
        lines = [d.describe(self.start_ns) for d in self.damage[:10]]
        if len(self.damage) > 10:
            lines.append(f"... and {len(self.damage) - 10} more")
        return f"bag {self.path} is damaged: " + "; ".join(lines)


class _Damaged(Exception):
    """A structural problem found while walking an MCAP file (internal to :func:`_check_mcap`)."""


def _u(fmt: str, buf: Any, offset: int) -> tuple[int, ...]:
    size = struct.calcsize(fmt)
    if offset < 0 or offset + size > len(buf):
        raise _Damaged(f"record runs past the end of the file at byte {offset}")
    return struct.unpack_from(fmt, buf, offset)


def _str_at(buf: Any, offset: int) -> tuple[str, int]:
    (n,) = _u("<I", buf, offset)
    if offset + 4 + n > len(buf):
        raise _Damaged(f"string runs past the end of the file at byte {offset}")
    return bytes(buf[offset + 4 : offset + 4 + n]).decode(errors="replace"), offset + 4 + n


def _decompress(compression: str, data: bytes, size: int) -> bytes:
    # rosbags' own table (none, lz4, zstd): what it cannot decompress, it cannot read either.
    if compression not in DECOMPRESSORS:
        raise _Damaged(f"unknown chunk compression {compression!r}")
    return DECOMPRESSORS[compression](data, size)


def _chunk_problem(buf: Any, index: tuple[int, ...], channels: dict[int, str]) -> tuple[str | None, bool]:
    """Check one chunk against its index entry; returns (what is wrong or None, whether a CRC was checked)."""
    start_ns, end_ns, offset, length = index[:4]
    if offset + length > len(buf) or length < 9 + 40:
        return "its record lies outside the file", False
    op, rec_len = struct.unpack_from("<BQ", buf, offset)
    if op != records.OP_CHUNK or rec_len != length - 9:
        return "the chunk record's header is damaged", False
    c_start, c_end, size, crc = struct.unpack_from("<QQQI", buf, offset + 9)
    if (c_start, c_end) != (start_ns, end_ns):
        return "the chunk's times do not match the index", False
    try:
        compression, pos = _str_at(buf, offset + 9 + 28)
        (stored,) = _u("<Q", buf, pos)
        pos += 8
        if pos + stored > offset + length:
            return "the chunk's data length is damaged", False
        raw = _decompress(compression, bytes(buf[pos : pos + stored]), size)
    except Exception as exc:  # _Damaged, or any decompressor error: the data is damaged
        return f"its data cannot be read ({exc})", False
    if len(raw) != size:
        return "its size does not match its header", False
    if crc and crc32(raw) != crc:
        return "its CRC does not match (the data was altered)", True
    # The records inside: every record must fit, every message must name a known channel.
    pos = 0
    while pos < len(raw):
        if pos + 9 > len(raw):
            return "a record inside it is cut short", bool(crc)
        op, n = struct.unpack_from("<BQ", raw, pos)
        if pos + 9 + n > len(raw):
            return "a record inside it runs past its end", bool(crc)
        if op == records.OP_MESSAGE:
            if n < 22:
                return "a message record inside it is too short", bool(crc)
            (cid,) = struct.unpack_from("<H", raw, pos + 9)
            if cid not in channels:
                return f"a message inside it names the unknown channel {cid}", bool(crc)
        pos += 9 + n
    return None, bool(crc)


def _crc_of(buf: Any, start: int, end: int) -> int:
    """CRC-32 of ``buf[start:end]`` (an mmap), block by block: a slice of an mmap is a copy, and the data
    section of a long recording is gigabytes."""
    crc = 0
    for i in range(start, end, _CRC_BLOCK):
        crc = crc32(buf[i : min(end, i + _CRC_BLOCK)], crc)
    return crc


def _check_mcap(path: Path) -> BagCheck:
    """Check one MCAP file: header, footer, summary CRC, and every chunk listed in the summary."""
    notes: list[str] = []
    with open(path, "rb") as f:
        if os.fstat(f.fileno()).st_size < len(records.MAGIC) * 2 + records.FOOTER_BYTES:
            return BagCheck(path, (BagDamage(path, "the MCAP file is truncated"),))
        with mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ) as buf:
            if buf[: len(records.MAGIC)] != records.MAGIC or buf[-len(records.MAGIC) :] != records.MAGIC:
                return BagCheck(path, (BagDamage(path, "the MCAP file is not closed (no end marker); "
                                                       "the recording was cut off"),))
            footer = len(buf) - len(records.MAGIC) - records.FOOTER_BYTES
            op, n, summary_start, _offsets_start, summary_crc = struct.unpack_from("<BQQQI", buf, footer)
            if op != records.OP_FOOTER or n != 20 or not 0 < summary_start <= footer:
                return BagCheck(path, (BagDamage(path, "the MCAP footer or its summary offset is damaged"),))
            if summary_crc and _crc_of(buf, summary_start, footer + 1 + 8 + 16) != summary_crc:
                return BagCheck(path, (BagDamage(path, "the bag's index (MCAP summary) fails its CRC"),))
            if not summary_crc:
                notes.append("the summary has no CRC")
            result = _check_chunks(path, buf, summary_start=summary_start, footer=footer, notes=notes)
            # The data-section CRC also covers what lies between the chunks (message indexes, schemas):
            # readers use the summary's copies, so damage there alone is noted, not refused.
            data_end = summary_start - 13
            if result.ok and data_end > 0:
                op, n, data_crc = struct.unpack_from("<BQI", buf, data_end)
                if (op == records.OP_DATA_END and n == 4 and data_crc
                        and _crc_of(buf, 0, data_end) != data_crc):
                    note = "bytes between the messages (message indexes) fail the data CRC; messages intact"
                    log.warning("bag %s: %s", path, note)
                    result = dataclasses.replace(result, notes=(*result.notes, note))
            return result


def _check_chunks(path: Path, buf: Any, *, summary_start: int, footer: int, notes: list[str]) -> BagCheck:
    channels: dict[int, str] = {}
    indexes: list[tuple[int, ...]] = []
    counts: list[dict[int, int]] = []
    pos = summary_start
    try:
        while pos < footer:
            op, n = _u("<BQ", buf, pos)
            body = pos + 9
            if body + n > footer:
                raise _Damaged("a summary record runs past the footer")
            if op == records.OP_CHANNEL:
                cid, _schema = _u("<HH", buf, body)
                channels[cid], _ = _str_at(buf, body + 4)
            elif op == records.OP_CHUNK_INDEX:
                head = _u("<QQQQ", buf, body)
                (map_len,) = _u("<I", buf, body + 32)
                entries = [_u("<HQ", buf, body + 36 + 10 * i) for i in range(map_len // 10)]
                (index_len,) = _u("<Q", buf, body + 36 + map_len)
                indexes.append(head)
                counts.append(_index_counts(entries, head, index_len))
            pos = body + n
    except _Damaged as exc:
        return BagCheck(path, (BagDamage(path, f"the bag's index is damaged: {exc}"),), notes=tuple(notes))
    damage = []
    checked = unchecked = 0
    for head, per_channel in zip(indexes, counts, strict=True):
        problem, had_crc = _chunk_problem(buf, head, channels)
        checked += had_crc
        unchecked += not had_crc and problem is None
        if problem:
            damage.append(BagDamage(
                file=path, what=problem, start_ns=head[0], end_ns=head[1], chunk_offset=head[2],
                topics=tuple(sorted({channels.get(c, f"channel {c}") for c in per_channel})),
                messages=sum(per_channel.values()),
            ))
    start = min((h[0] for h in indexes), default=0)
    return BagCheck(path, tuple(damage), chunks_checked=checked, chunks_without_crc=unchecked, start_ns=start,
                    notes=tuple(notes))


def _index_counts(entries: list[tuple[int, ...]], head: tuple[int, ...], index_len: int) -> dict[int, int]:
    """Messages per channel of a chunk, from the sizes of its message index records (as rosbags counts)."""
    offsets = sorted((off, cid) for cid, off in entries)
    ends = [off for off, _ in offsets[1:]] + [head[2] + head[3] + index_len]
    return {cid: max(0, (end - off - 15) // 16) for (off, cid), end in zip(offsets, ends, strict=True)}


def check_bag(path: str | Path) -> BagCheck:
    """Verify a bag's MCAP file(s): chunk CRCs, summary CRC, record structure.

    Parameters
    ----------
    path : path
        A rosbag2 directory (its ``*.mcap`` files are checked; an SQLite bag has nothing to check) or an
        ``.mcap`` file.

    Returns
    -------
    BagCheck
        ``ok`` when nothing is damaged; ``describe()`` names the damaged topics and times.
    """
    path = Path(path)
    files = sorted(path.glob("*.mcap")) if path.is_dir() else [path]
    damage: list[BagDamage] = []
    checked = unchecked = 0
    starts = []
    notes: list[str] = []
    for file in files:
        result = _check_mcap(file)
        damage += result.damage
        checked += result.chunks_checked
        unchecked += result.chunks_without_crc
        notes += result.notes
        if result.start_ns:
            starts.append(result.start_ns)
    return BagCheck(path, tuple(damage), chunks_checked=checked, chunks_without_crc=unchecked,
                    start_ns=min(starts, default=0), notes=tuple(notes))

