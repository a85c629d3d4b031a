"""The bag writer's own state: a long recording costs no memory per message, and a closed bag is whole."""

from __future__ import annotations

import tracemalloc

from rclpy.serialization import serialize_message
from std_msgs.msg import String

from terrain_mapping.bag import checks
from terrain_mapping.bag.checks import check_bag
from terrain_mapping.bag.metadata import offered_qos
from terrain_mapping.bag.reader import open_bag
from terrain_mapping.bag.typestore import project_typestore
from terrain_mapping.bag.writer import BagWriter
from terrain_mapping.ros import topics


def _writer(path):
    writer = BagWriter(path)
    writer.open()
    conn = writer.add_connection(
        "/chatter", "std_msgs/msg/String", typestore=project_typestore(),
        offered_qos_profiles=[offered_qos(topics.QosSettings(depth=10, transient_local=False))],
    )
    return writer, conn


def test_a_long_recording_keeps_no_memory_per_message_and_closes_into_a_whole_bag(tmp_path):
    writer, conn = _writer(tmp_path / "bag")
    raw = serialize_message(String(data="x" * 200))
    for t in range(1000):  # warm: the writer's fixed state, the allocator's pools
        writer.write(conn, t, raw)
    tracemalloc.start()
    try:
        before = tracemalloc.get_traced_memory()[0]
        for t in range(1000, 5000):
            writer.write(conn, t, raw)
        grown = tracemalloc.get_traced_memory()[0] - before
    finally:
        tracemalloc.stop()
    # Kept in memory, the summary's chunk index would be ~120 bytes a message: ~480 kB here.
    assert grown < 32 * 1024, f"{grown} bytes kept for 4,000 messages"
    writer.close()
    assert sorted(p.name for p in (tmp_path / "bag").iterdir()) == ["bag.mcap", "metadata.yaml"]
    check = check_bag(tmp_path / "bag")
    assert check.ok and check.chunks_checked == 5000, check.describe()
    reader = open_bag(tmp_path / "bag")
    try:
        times = [t for _conn, t, _raw in reader.messages()]
    finally:
        reader.close()
    assert times == list(range(5000))


def test_an_aborted_recording_leaves_no_spool_or_reserve_behind(tmp_path):
    writer, conn = _writer(tmp_path / "bag")
    writer.write(conn, 1, serialize_message(String(data="x")))
    assert writer.storage is not None
    writer.storage.abort()
    assert [p.name for p in (tmp_path / "bag").iterdir()] == ["bag.mcap"]


def test_checking_a_bag_reads_it_block_by_block_not_into_memory_whole(tmp_path, monkeypatch):
    writer, conn = _writer(tmp_path / "bag")
    raw = serialize_message(String(data="x" * 10_000))
    for t in range(800):  # 8 MB of data section
        writer.write(conn, t, raw)
    writer.close()
    monkeypatch.setattr(checks, "_CRC_BLOCK", 1 << 20)
    tracemalloc.start()
    try:
        check = check_bag(tmp_path / "bag")
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert check.ok and check.chunks_checked == 800, check.describe()
    assert peak < 3 << 20, f"checking an 8 MB bag took {peak / 2**20:.1f} MB"
