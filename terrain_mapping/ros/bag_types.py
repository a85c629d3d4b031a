"""The project's bags: the rosbags typestore, a checksummed MCAP writer, and a reader that checks first.

* **Types.** A Jazzy typestore plus ``terrain_mapping_msgs`` and ``grid_map_msgs``; the definitions are
  read from the installed ``share/<pkg>/msg`` (next to the importable Python package) or, in a source
  checkout, from ``msg_defs/msg`` and ``msg_defs/compat``.
* **Writing** (:class:`BagWriter`). rosbags' rosbag2 ``Writer`` (``metadata.yaml``, connections, type
  hashes) over our own MCAP storage, :class:`ChunkPerMessageStorage`. rosbags' MCAP storage writes every
  chunk's CRC as 0 ("none") and keeps up to 1 MiB of messages in memory, so a flipped byte replays
  silently and a full disk or a kill loses the chunk in memory. Ours writes each message as its own
  chunk with its CRC-32, straight to the file, plus the summary and data-section CRCs; a message is on
  disk, whole, or not at all (a failed write is cut off again), and a reserve file keeps room for the
  summary and ``metadata.yaml``, so even a full disk leaves a closed bag ending at its last complete
  message. The layout is plain MCAP, read by rosbags ``AnyReader``, ``mcap``/``mcap_ros2`` and Foxglove.
* **Metadata like Jazzy's rosbag2.** ``ros_distro: jazzy`` (rosbags writes ``rosbags``), and each
  topic's ``offered_qos_profiles`` in rosbag2's format 9 (:func:`offered_qos`; durations infinite and
  liveliness automatic, as rosbag2 reads them off a Fast DDS publisher), so a player can offer what
  the recording's publishers did: transient local stays transient local, and the latched map stays
  latched. :func:`recorded_qos` reads them back.
* **Reading** (:func:`open_bag`). The bag is opened with rosbags and checked: the project's topics must
  carry the project's types (a foreign type is refused, naming it), and every chunk's CRC, the summary's
  CRC and the record structure are verified (:func:`check_bag`). Reading a damaged bag's messages raises
  :class:`DamagedBagError` naming each damaged topic and time; ``skip_damaged=True`` reads around the
  damage instead (or, for a caller that does not pass it, inside ``with reading_around_damage():``).
  Bags written without CRCs (rosbags' own writer, ``bags/jacksboro_small``) are checked
  for structure only.

ROS-free: rosbags only.
"""

from __future__ import annotations

import dataclasses
import errno
import functools
import importlib
import logging
import mmap
import os
import re
import struct
from binascii import crc32
from collections import Counter
from collections.abc import Collection, Generator, Iterable, Iterator, Mapping
from contextlib import contextmanager
from contextvars import ContextVar
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from rosbags.highlevel import AnyReader
from rosbags.interfaces import (
    Connection,
    ConnectionExtRosbag2,
    MessageDefinitionFormat,
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.rosbag2.enums import CompressionMode
from rosbags.rosbag2.storage_mcap import DECOMPRESSORS, McapReader
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

from terrain_mapping.domain.errors import BagError
from terrain_mapping.ros.topics import QosSettings, graph_type

__all__ = [
    "PROJECT_MSG_PACKAGE",
    "RESERVE_BASE_BYTES",
    "BagCheck",
    "BagDamage",
    "BagWriteError",
    "BagWriter",
    "ChunkPerMessageStorage",
    "INFINITE_DURATION",
    "MSG_PACKAGES",
    "ROS_DISTRO",
    "DamagedBagError",
    "ProjectBagReader",
    "check_bag",
    "iter_raw_messages",
    "message_definition",
    "msg_definition_dir",
    "offered_qos",
    "open_bag",
    "project_typestore",
    "reading_around_damage",
    "recorded_qos",
]

log = logging.getLogger(__name__)

PROJECT_MSG_PACKAGE = "terrain_mapping_msgs"


class DamagedBagError(BagError):
    """A bag's checksums or structure show damage; the message names each damaged topic and time."""


class BagWriteError(BagError):
    """Writing a bag failed (disk full, I/O error); the bag stays closable at its last complete message."""


#: The message packages whose ``.msg`` files the typestore adds to rosbags' Jazzy store: the package's
#: folder in a source checkout and a file that must be there. ``grid_map_msgs`` is not in that store
#: (``tf2_msgs`` is, and its definitions are taken from there); where the environment lacks it,
#: ``msg_defs/compat`` builds an interface-compatible copy, so the bags embed the same text either way.
MSG_PACKAGES: dict[str, tuple[str, str]] = {
    PROJECT_MSG_PACKAGE: ("msg_defs/msg", "RadarScan.msg"),
    "grid_map_msgs": ("msg_defs/compat/grid_map_msgs/msg", "GridMap.msg"),
    "tf2_msgs": ("msg_defs/compat/tf2_msgs/msg", "TFMessage.msg"),
}


def msg_definition_dir(package: str = PROJECT_MSG_PACKAGE) -> Path:
    """The directory holding ``package``'s ``.msg`` files (one of :data:`MSG_PACKAGES`).

    The installed ``share/<package>/msg`` next to the importable Python package comes first (a
    colcon-built or a ROS install's package), then the source checkout's folder.
    """
    source, probe = MSG_PACKAGES[package]
    candidates = []
    try:
        # colcon or a ROS install: <prefix>/lib/python3.X/site-packages/<package>/__init__.py
        module = importlib.import_module(package)
        prefix = Path(str(module.__file__)).absolute().parents[4]  # not resolved: symlink installs
        candidates.append(prefix / "share" / package / "msg")
    except (ImportError, TypeError, IndexError):
        pass
    candidates.append(Path(__file__).resolve().parents[2] / source)
    for path in candidates:
        if (path / probe).is_file():
            return path
    raise BagError(
        f"cannot find the {package} .msg files (looked in {', '.join(map(str, candidates))}); "
        "run `make build`"
    )


@functools.lru_cache(maxsize=1)
def project_typestore() -> Typestore:
    """A Jazzy typestore with every ``terrain_mapping_msgs`` and ``grid_map_msgs`` message registered.

    A message the Jazzy store has already (``tf2_msgs/msg/TFMessage``) keeps the store's definition.
    """
    store = get_typestore(Stores.ROS2_JAZZY)
    types = {}
    for package in MSG_PACKAGES:
        for path in sorted(msg_definition_dir(package).glob("*.msg")):
            name = f"{package}/msg/{path.stem}"
            if name not in store.fielddefs:
                types.update(get_types_from_msg(path.read_text(), name))
    store.register(types)
    return store


# -- rosbag2 metadata as Jazzy writes it --------------------------------------------------------------
#: The distribution the bags are written for (``metadata.yaml`` ``ros_distro``).
ROS_DISTRO = "jazzy"
#: rmw's infinite duration (RMW_DURATION_INFINITE, INT64_MAX ns), as rosbag2 writes an unset deadline,
#: lifespan or liveliness lease it read off a publisher.
INFINITE_DURATION = QosTime(sec=9_223_372_036, nsec=854_775_807)
_DISTRO_LINE = re.compile(r"^(\s*ros_distro:) rosbags$", re.MULTILINE)


def _as_jazzy(metadata: str) -> str:
    """rosbags' metadata text with ``ros_distro: jazzy`` in place of its own name."""
    return _DISTRO_LINE.sub(rf"\1 {ROS_DISTRO}", metadata)


def offered_qos(settings: QosSettings) -> Qos:
    """The offered QoS profile of a publisher with ``settings``, for a bag's ``offered_qos_profiles``."""
    return Qos(
        history=QosHistory.KEEP_LAST,
        depth=settings.depth,
        reliability=QosReliability.RELIABLE if settings.reliable else QosReliability.BEST_EFFORT,
        durability=QosDurability.TRANSIENT_LOCAL if settings.transient_local else QosDurability.VOLATILE,
        deadline=INFINITE_DURATION,
        lifespan=INFINITE_DURATION,
        liveliness=QosLiveliness.AUTOMATIC,
        liveliness_lease_duration=INFINITE_DURATION,
        avoid_ros_namespace_conventions=False,
    )


def recorded_qos(connection: Connection) -> QosSettings | None:
    """The QoS a player should offer on ``connection``'s topic, from its recorded offered profiles.

    As rosbag2's player adapts to several publishers: transient local only if every recorded publisher
    was, reliable only if every one was, and the deepest history. None when the bag recorded none (a bag
    written before this was recorded, or by another recorder that left them out).
    """
    ext = connection.ext
    profiles = list(ext.offered_qos_profiles) if isinstance(ext, ConnectionExtRosbag2) else []
    if not profiles:
        return None
    return QosSettings(
        depth=max(1, *(p.depth for p in profiles)),
        transient_local=all(p.durability == QosDurability.TRANSIENT_LOCAL for p in profiles),
        reliable=all(p.reliability == QosReliability.RELIABLE for p in profiles),
    )


@functools.cache
def message_definition(msgtype: str) -> str:
    """The full ``ros2msg`` definition of ``msgtype`` (``"pkg/msg/Name"``) that the bags embed.

    rosbags' writer makes the same call for each connection of a bag (with :func:`project_typestore`),
    so a live view that uses this text shows the messages exactly as a bag records them: the type's
    own fields, then every type it uses after an ``====`` ``MSG: pkg/msg/Name`` separator.

    Raises
    ------
    BagError
        ``msgtype`` is neither a Jazzy type nor one of the project's.
    """
    try:
        text, _md5 = project_typestore().generate_msgdef(msgtype, ros_version=2)
    except Exception as exc:  # rosbags raises its own TypesysError (a KeyError underneath) for unknown types
        raise BagError(f"no message definition for {msgtype!r}: {exc}") from exc
    return text


# -- MCAP records (https://mcap.dev/spec) -------------------------------------------------------------
_MAGIC = b"\x89MCAP0\r\n"
_OP_HEADER, _OP_FOOTER, _OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE = 0x01, 0x02, 0x03, 0x04, 0x05
_OP_CHUNK, _OP_MESSAGE_INDEX, _OP_CHUNK_INDEX, _OP_STATISTICS = 0x06, 0x07, 0x08, 0x0B
_OP_METADATA, _OP_METADATA_INDEX, _OP_SUMMARY_OFFSET, _OP_DATA_END = 0x0C, 0x0D, 0x0E, 0x0F
#: Footer record: opcode, length 20, summary_start, summary_offset_start, summary_crc; then the magic.
_FOOTER_BYTES = 1 + 8 + 20
#: One chunk index record for a one-channel chunk, as written below (bytes).
_CHUNK_INDEX_BYTES = 9 + 32 + 4 + 10 + 8 + 4 + 16
#: Room kept free beside a bag for its summary and metadata.yaml, on top of what its size needs: the
#: rosbag2 metadata (written twice: in the MCAP and as metadata.yaml) with the run's custom data.
RESERVE_BASE_BYTES = 64 * 1024
_RESERVE_NAME = ".space-reserve"
#: Beside the MCAP file while it is written: the chunk index records of the summary, one per message.
_CHUNK_INDEX_SPOOL = ".chunk-index"
#: Bytes of the chunk index spool copied into the summary per read.
_SPOOL_BLOCK = 1 << 20
#: Bytes of a bag checked per CRC step (each a copy out of the file's mmap).
_CRC_BLOCK = 16 << 20


def _record(op: int, body: bytes) -> bytes:
    return struct.pack("<BQ", op, len(body)) + body


def _string(text: str) -> bytes:
    raw = text.encode()
    return struct.pack("<I", len(raw)) + raw


def _pwrite_all(fd: int, data: bytes, offset: int) -> None:
    """Write all of ``data`` at ``offset`` (``os.pwrite`` may write less than asked)."""
    view = memoryview(data)
    while view:
        n = os.pwrite(fd, view, offset)
        if n <= 0:  # pragma: no cover - a regular file either writes or raises
            raise OSError(errno.EIO, "short write")
        view, offset = view[n:], offset + n


class ChunkPerMessageStorage:
    """MCAP storage for rosbags' rosbag2 ``Writer``: each message its own CRC-checked chunk, on disk at once.

    Implements rosbags' ``StorageWriter`` protocol (``add_msgtype``, ``add_connection``, ``write``,
    ``close``, ``abort``). Why one message per chunk: a chunk is MCAP's unit of checksum, so damage is
    pinned to one message (its topic and time), a reader skipping damage loses only that message, and
    nothing waits in memory for a chunk to fill, so a write error or a kill costs no accepted message.
    It costs ~200 bytes a message (chunk header, message index, chunk index), under 1 % of a scan.
    The summary's chunk index records (one per message) wait in a spool file beside the bag rather than
    in memory, so a recording's memory stays flat however long it runs (~1 kB per scan otherwise).

    Writes are positional (``os.pwrite`` at the end of the last complete record), so a failed write is
    simply overwritten or cut off at close: the file never holds half a message. Beside the MCAP file a
    reserve file is kept at least as large as the summary and metadata will need; :meth:`close` deletes
    it first, so the bag can be closed on a disk that filled up during the recording.
    """

    def __init__(self, path: Path, compression: CompressionMode) -> None:
        if compression not in (CompressionMode.NONE, CompressionMode.MESSAGE):
            raise BagError(f"{type(self).__name__} writes uncompressed chunks; got compression {compression}")
        self.path = path / f"{path.name}.mcap"
        self._reserve_path = path / _RESERVE_NAME
        self._spool_path = path / _CHUNK_INDEX_SPOOL
        self._fd = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
        self._spool_fd: int | None = None
        self._reserve_fd: int | None = None
        self._reserve_bytes = 0
        #: Bytes the rosbag2 metadata (with custom data) will take; set by :class:`BagWriter`.
        self.metadata_bytes = 0
        self._pos = 0
        self._data_crc = 0
        self._schemas: dict[str, tuple[int, bytes]] = {}
        self._channels: list[bytes] = []
        self._chunks = 0  # messages written, one chunk each; their chunk indexes are in the spool
        self._spool_bytes = 0
        self._counts: dict[int, int] = {}
        self._start_ns = 2**63 - 1
        self._end_ns = 0
        self._closed = False
        try:
            self._spool_fd = os.open(self._spool_path, os.O_RDWR | os.O_CREAT | os.O_TRUNC, 0o644)
            self._append(_MAGIC + _record(_OP_HEADER, _string("ros2") + _string("terrain_mapping")))
            self._keep_reserve()
        except BaseException:
            self.abort()
            raise

    # -- space ------------------------------------------------------------------------------------
    def _summary_bound(self) -> int:
        """An upper bound on what :meth:`close` and the metadata.yaml after it will write (bytes)."""
        schemas = sum(len(rec) for _, rec in self._schemas.values())
        channels = sum(len(rec) for rec in self._channels)
        chunk_indexes = _CHUNK_INDEX_BYTES * (self._chunks + 1)
        stats = 64 + 10 * len(self._counts)
        return RESERVE_BASE_BYTES + 2 * self.metadata_bytes + 2 * (schemas + channels + chunk_indexes + stats)

    def _keep_reserve(self) -> None:
        """Grow the reserve file to the summary bound (in steps, so it is not reallocated per message)."""
        need = self._summary_bound()
        if self._reserve_bytes >= need:
            return
        target = need + max(need // 2, RESERVE_BASE_BYTES)
        if self._reserve_fd is None:
            self._reserve_fd = os.open(self._reserve_path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        # posix_fallocate allocates the blocks (a sparse file would reserve nothing).
        os.posix_fallocate(self._reserve_fd, 0, target)
        self._reserve_bytes = target

    def _release_reserve(self) -> None:
        fd, self._reserve_fd = self._reserve_fd, None
        if fd is not None:
            os.close(fd)
        self._reserve_path.unlink(missing_ok=True)
        self._reserve_bytes = 0

    def _append(self, data: bytes) -> None:
        """Write ``data`` after the last complete record, or raise with the file logically unchanged."""
        _pwrite_all(self._fd, data, self._pos)
        self._pos += len(data)
        self._data_crc = crc32(data, self._data_crc)

    def _drop_spool(self) -> None:
        fd, self._spool_fd = self._spool_fd, None
        if fd is not None:
            os.close(fd)
        self._spool_path.unlink(missing_ok=True)

    # -- the StorageWriter protocol -----------------------------------------------------------------
    def add_msgtype(self, connection: Connection) -> None:
        """Register the schema of ``connection.msgtype`` (written at once, outside any chunk)."""
        encoding = "ros2idl" if connection.msgdef.format == MessageDefinitionFormat.IDL else "ros2msg"
        schema_id = len(self._schemas) + 1
        body = struct.pack("<H", schema_id) + _string(connection.msgtype) + _string(encoding)
        rec = _record(_OP_SCHEMA, body + _string(connection.msgdef.data))
        self._append(rec)
        self._schemas[connection.msgtype] = (schema_id, rec)
        self._keep_reserve()

    def add_connection(self, connection: Connection, offered_qos_profiles: str) -> None:
        """Register a channel (``connection.id``) for messages of one topic and type."""
        ext = connection.ext
        encoding = ext.serialization_format if isinstance(ext, ConnectionExtRosbag2) else "cdr"
        meta = _string("offered_qos_profiles") + _string(offered_qos_profiles)
        body = struct.pack("<HH", connection.id, self._schemas[connection.msgtype][0])
        rec = _record(_OP_CHANNEL, body + _string(connection.topic) + _string(encoding)
                      + struct.pack("<I", len(meta)) + meta)
        self._append(rec)
        self._channels.append(rec)
        self._counts[connection.id] = 0
        self._keep_reserve()

    def write(self, connection: Connection, timestamp: int, data: bytes | memoryview) -> None:
        """Write one message as its own chunk, and its chunk index to the spool; all or nothing.

        Raises
        ------
        BagWriteError
            The reserve could not grow or the write failed (the message is not in the bag).
        """
        cid = connection.id
        try:
            self._keep_reserve()  # first, so a disk too full for the summary refuses the message
            seq = self._counts[cid] + 1
            message = _record(_OP_MESSAGE, struct.pack("<HIQQ", cid, seq & 0xFFFFFFFF, timestamp, timestamp)
                              + bytes(data))
            chunk = _record(
                _OP_CHUNK,
                struct.pack("<QQQI", timestamp, timestamp, len(message), crc32(message))
                + _string("")
                + struct.pack("<Q", len(message))
                + message,
            )
            index = _record(_OP_MESSAGE_INDEX, struct.pack("<HIQQ", cid, 16, timestamp, 0))
            chunk_start = self._pos
            chunk_index = _record(
                _OP_CHUNK_INDEX,
                struct.pack("<QQQQ", timestamp, timestamp, chunk_start, len(chunk))
                + struct.pack("<IHQ", 10, cid, chunk_start + len(chunk))
                + struct.pack("<Q", len(index))
                + _string("")
                + struct.pack("<QQ", len(message), len(message)),
            )
            assert self._spool_fd is not None  # open until close or abort
            # The spool first: a message whose index cannot be kept is not written (a failed chunk write
            # after it leaves the spool's tail unused, overwritten by the next index).
            _pwrite_all(self._spool_fd, chunk_index, self._spool_bytes)
            self._append(chunk + index)
        except OSError as exc:
            raise BagWriteError(f"cannot write to {self.path}: {exc.strerror or exc}") from exc
        self._spool_bytes += len(chunk_index)
        self._chunks += 1
        self._counts[cid] = seq
        self._start_ns = min(self._start_ns, timestamp)
        self._end_ns = max(self._end_ns, timestamp)

    def expect_metadata(self, nbytes: int) -> None:
        """Size the reserve for rosbag2 metadata of about ``nbytes`` (custom data included)."""
        self.metadata_bytes = int(nbytes)
        self._keep_reserve()

    def close(self, version: int, metadata: str) -> None:
        """Write the metadata record, the summary with its CRC and the footer; drop the reserve.

        Raises
        ------
        BagWriteError
            The summary could not be written even into the reserve's room.
        """
        del version  # the rosbag2 version is in ``metadata``
        try:
            self._release_reserve()
            self._write_summary(_as_jazzy(metadata))
            self._drop_spool()
        except OSError as exc:
            raise BagWriteError(f"cannot close {self.path}: {exc.strerror or exc}") from exc

    def _spooled_chunk_indexes(self) -> Iterator[bytes]:
        """The chunk index records written so far, in order, in blocks of :data:`_SPOOL_BLOCK` bytes."""
        assert self._spool_fd is not None
        offset = 0
        while offset < self._spool_bytes:
            block = os.pread(self._spool_fd, min(_SPOOL_BLOCK, self._spool_bytes - offset), offset)
            if not block:  # pragma: no cover - the spool holds what was written to it
                raise OSError(errno.EIO, f"the chunk index spool {self._spool_path} ends early")
            offset += len(block)
            yield block

    def _write_summary(self, metadata: str) -> None:
        """The metadata record, the data end, the summary (its chunk indexes copied from the spool block by
        block, so closing takes no memory in proportion to the bag either) and the footer."""
        meta_start = self._pos
        meta_map = _string("serialized_metadata") + _string(metadata)
        self._append(_record(_OP_METADATA, _string("rosbag2") + struct.pack("<I", len(meta_map)) + meta_map))
        meta_len = self._pos - meta_start
        self._append(_record(_OP_DATA_END, struct.pack("<I", self._data_crc)))
        summary_start = self._pos
        start, end = (self._start_ns, self._end_ns) if self._chunks else (0, 0)
        counts = b"".join(struct.pack("<HQ", cid, n) for cid, n in sorted(self._counts.items()))
        stats = _record(
            _OP_STATISTICS,
            struct.pack("<QHIIIIQQ", sum(self._counts.values()), len(self._schemas), len(self._channels),
                        0, 1, self._chunks, start, end)
            + struct.pack("<I", len(counts)) + counts,
        )
        groups: list[tuple[int, int, Iterable[bytes]]] = [  # opcode, length, its bytes in parts
            (_OP_SCHEMA, *_parts(rec for _, rec in self._schemas.values())),
            (_OP_CHANNEL, *_parts(self._channels)),
            (_OP_CHUNK_INDEX, self._spool_bytes, self._spooled_chunk_indexes()),
            (_OP_METADATA_INDEX, *_parts([_record(_OP_METADATA_INDEX, struct.pack("<QQ", meta_start, meta_len)
                                                  + _string("rosbag2"))])),
            (_OP_STATISTICS, *_parts([stats])),
        ]
        summary_crc = 0
        offsets = bytearray()
        for op, length, parts in groups:
            if length:
                offsets += _record(_OP_SUMMARY_OFFSET, struct.pack("<BQQ", op, self._pos, length))
                for part in parts:
                    self._append(part)
                    summary_crc = crc32(part, summary_crc)
        summary_offset_start = self._pos
        footer_head = struct.pack("<BQQQ", _OP_FOOTER, 20, summary_start, summary_offset_start)
        summary_crc = crc32(footer_head, crc32(bytes(offsets), summary_crc))
        self._append(bytes(offsets) + footer_head + struct.pack("<I", summary_crc) + _MAGIC)
        # A failed write may have left bytes after the last complete record: cut them off.
        os.ftruncate(self._fd, self._pos)
        os.close(self._fd)
        self._closed = True

    def abort(self) -> None:
        """Close the file without a summary (the bag is unreadable) and drop the reserve and the spool."""
        if not self._closed:
            self._closed = True
            os.close(self._fd)
        self._release_reserve()
        self._drop_spool()


def _parts(records: Iterable[bytes]) -> tuple[int, list[bytes]]:
    """``records`` as a summary group: its length in bytes and its parts."""
    parts = list(records)
    return sum(len(p) for p in parts), parts


class BagWriter(Writer):
    """rosbags' rosbag2 writer (format 9, ``metadata.yaml``) over :class:`ChunkPerMessageStorage`.

    ``BagWriter(bag_dir)`` then ``set_custom_data``, ``open``, ``add_connection``, ``write``, ``close``, as
    for rosbags' ``Writer``. :meth:`write` raises :class:`BagWriteError` when a message cannot be written;
    the bag can still be closed and holds every message written before it.
    """

    STORAGE_PLUGINS = {StoragePlugin.MCAP: ChunkPerMessageStorage}  # noqa: RUF012 (rosbags' class table)

    def __init__(self, path: str | Path) -> None:
        super().__init__(Path(path), version=9, storage_plugin=StoragePlugin.MCAP)

    def open(self) -> None:
        """Create the bag directory and its MCAP file, with a reserve sized for this bag's metadata."""
        try:
            super().open()
            storage = self.storage
            if isinstance(storage, ChunkPerMessageStorage):
                storage.expect_metadata(4096 + sum(len(k) + len(v) for k, v in self.custom_data.items()))
        except OSError as exc:
            raise BagWriteError(f"cannot create the bag {self.path}: {exc.strerror or exc}") from exc

    def close(self) -> None:
        """Close the MCAP file and write ``metadata.yaml`` (``ros_distro: jazzy``)."""
        super().close()
        # rosbags names itself as the distribution; the MCAP's copy was fixed as the storage closed.
        # A rewrite that fails (a disk that filled up) leaves rosbags' metadata.yaml, still readable.
        try:
            text = self.metapath.read_text(encoding="utf-8")
            fixed = _as_jazzy(text)
            if fixed != text:
                tmp = self.metapath.with_suffix(".yaml.tmp")
                tmp.write_text(fixed, encoding="utf-8")
                tmp.replace(self.metapath)
        except OSError as exc:
            log.warning("could not set ros_distro: %s in %s: %s", ROS_DISTRO, self.metapath, exc)


# -- checking -----------------------------------------------------------------------------------------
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
    if op != _OP_CHUNK or rec_len != length - 9:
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
        if op == _OP_MESSAGE:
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
        if os.fstat(f.fileno()).st_size < len(_MAGIC) * 2 + _FOOTER_BYTES:
            return BagCheck(path, (BagDamage(path, "the MCAP file is truncated"),))
        with mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ) as buf:
            if buf[: len(_MAGIC)] != _MAGIC or buf[-len(_MAGIC) :] != _MAGIC:
                return BagCheck(path, (BagDamage(path, "the MCAP file is not closed (no end marker); "
                                                       "the recording was cut off"),))
            footer = len(buf) - len(_MAGIC) - _FOOTER_BYTES
            op, n, summary_start, _offsets_start, summary_crc = struct.unpack_from("<BQQQI", buf, footer)
            if op != _OP_FOOTER or n != 20 or not 0 < summary_start <= footer:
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
                if op == _OP_DATA_END and n == 4 and data_crc and _crc_of(buf, 0, data_end) != data_crc:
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
            if op == _OP_CHANNEL:
                cid, _schema = _u("<HH", buf, body)
                channels[cid], _ = _str_at(buf, body + 4)
            elif op == _OP_CHUNK_INDEX:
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


# -- reading ------------------------------------------------------------------------------------------
class ProjectBagReader(AnyReader):
    """rosbags' ``AnyReader`` that refuses to read a damaged bag's messages, or reads around the damage.

    Made by :func:`open_bag`. ``check`` is the :class:`BagCheck` of the bag. With ``skip_damaged`` the
    damaged chunks are left out of the reading (each logged once) and the connections' ``msgcount``
    counts only the intact messages.
    """

    check: BagCheck
    skip_damaged: bool = False

    def messages(
        self,
        connections: Collection[Connection] = (),
        start: int | None = None,
        stop: int | None = None,
    ) -> Generator[tuple[Connection, int, bytes], None, None]:
        """As ``AnyReader.messages``; raises :class:`DamagedBagError` at once for a damaged bag."""
        if not self.check.ok and not self.skip_damaged:
            raise DamagedBagError(
                f"{self.check.describe()}. Nothing was read; "
                "`terrain-mapping replay --skip-damaged` replays the intact messages"
            )
        return super().messages(connections, start, stop)

    def _leave_out_damage(self) -> None:
        bad = {(d.file.resolve(), d.chunk_offset) for d in self.check.damage}
        lost: Counter[str] = Counter()
        for storage in _mcap_storages(self):
            file = Path(str(storage.path)).resolve()
            topic_of = {c.id: c.topic for c in storage.connections}
            keep = []
            for chunk in storage.chunks:
                if (file, chunk.chunk_start_offset) in bad:
                    lost.update({topic_of.get(cid, "?"): n for cid, n in chunk.channel_count.items()})
                else:
                    keep.append(chunk)
            storage.chunks[:] = keep
        self.connections = [c._replace(msgcount=max(0, c.msgcount - lost[c.topic])) for c in self.connections]
        for d in self.check.damage:
            log.warning("skipping a damaged part of bag %s: %s", self.check.path,
                        d.describe(self.check.start_ns))


def _mcap_storages(reader: AnyReader) -> list[McapReader]:
    """The rosbags MCAP storages behind an ``AnyReader`` (rosbag2 directory or a bare ``.mcap``)."""
    found: list[McapReader] = []
    for r in reader.readers:
        storage = getattr(r, "storage", None)
        for s in getattr(storage, "storages", [storage]):
            if isinstance(s, McapReader):
                found.append(s)
    return found


_SKIP_DAMAGED: ContextVar[bool] = ContextVar("skip_damaged", default=False)


@contextmanager
def reading_around_damage(skip: bool = True) -> Iterator[None]:
    """Within the block, :func:`open_bag` without an explicit ``skip_damaged`` uses ``skip``.

    For a command that opens a bag through code that has no such option (``terrain-mapping replay
    --skip-damaged`` around :func:`~terrain_mapping.run.replay.replay_bag`).
    """
    token = _SKIP_DAMAGED.set(skip)
    try:
        yield
    finally:
        _SKIP_DAMAGED.reset(token)


def open_bag(
    path: str | Path,
    *,
    skip_damaged: bool | None = None,
    expected_types: Mapping[str, str] | None = None,
) -> ProjectBagReader:
    """Open a rosbag2 directory or an ``.mcap`` file for reading, with the project's types known; check it.

    Parameters
    ----------
    path : path
        rosbag2 directory or ``.mcap`` file.
    skip_damaged : bool, optional
        Read around damaged chunks (logged) instead of refusing to read the messages; default False, or
        what an enclosing :func:`reading_around_damage` says.
    expected_types : mapping of topic → type, optional
        The type each of these topics (absolute names) must carry when present; defaults to the
        project's topics in any namespace (:func:`~terrain_mapping.ros.topics.graph_type`: a
        ``/uav1/radar/scan`` is a RadarScan). ``{}`` accepts anything.

    Raises
    ------
    BagError
        The path does not exist or is not a readable bag (an unclosed recording is named as such), or a
        project topic carries a foreign type.
    DamagedBagError
        From the reader's ``messages()``: the checksums show damage (names the topics and times); also
        here when the bag's index itself is damaged, which cannot be read around.
    """
    path = Path(path)
    if skip_damaged is None:
        skip_damaged = _SKIP_DAMAGED.get()
    if not path.exists():
        raise BagError(f"bag {path} does not exist")
    if path.is_dir() and not (path / "metadata.yaml").exists() and any(path.glob("*.mcap")):
        raise BagError(
            f"bag {path} was never closed: it has no metadata.yaml (the recording was killed before it "
            "could close the bag)"
        )
    try:
        reader = ProjectBagReader([path], default_typestore=project_typestore())
        reader.open()
    except Exception as exc:  # rosbags raises several types (ReaderError, FileNotFoundError, ...)
        try:
            check: BagCheck | None = check_bag(path)
        except (OSError, ValueError):
            check = None
        if check is not None and not check.ok:
            raise DamagedBagError(f"{check.describe()}; it cannot be opened ({exc})") from exc
        raise BagError(f"cannot open bag {path}: {exc}") from exc
    try:
        for conn in reader.connections:
            want = graph_type(conn.topic) if expected_types is None else expected_types.get(conn.topic)
            if want is not None and conn.msgtype != want:
                raise BagError(
                    f"bag {path}: topic {conn.topic} carries {conn.msgtype}, not {want}; "
                    "this is not a terrain-mapping recording of that topic"
                )
        reader.check = check_bag(path)
        reader.skip_damaged = skip_damaged
        if not reader.check.ok:
            if not reader.check.skippable:
                raise DamagedBagError(f"{reader.check.describe()}; it cannot be read around")
            if skip_damaged:
                reader._leave_out_damage()
    except BaseException:
        reader.close()
        raise
    return reader


def iter_raw_messages(
    reader: AnyReader, topics: Iterable[str] | None = None
) -> Iterator[tuple[str, str, int, bytes]]:
    """Yield ``(topic, msgtype, timestamp_ns, raw_cdr)`` in log-time order."""
    wanted = set(topics) if topics is not None else None
    conns = [c for c in reader.connections if wanted is None or c.topic in wanted]
    for conn, timestamp, raw in reader.messages(connections=conns):
        yield conn.topic, conn.msgtype, timestamp, raw
