"""Bags are checked, not trusted (issue 11): chunk CRCs written and verified, damage named, read around.

One lockstep run of ``config/test_small.yaml`` is recorded; each test damages a copy of its bag and
checks what the reader, ``check_bag`` and ``terrain-mapping replay`` make of it.
"""

from __future__ import annotations

import shutil
import struct
from pathlib import Path

import pytest
import yaml
from mcap.reader import make_reader
from mcap.stream_reader import StreamReader

from terrain_mapping.bag.checks import check_bag
from terrain_mapping.bag.reader import DamagedBagError, open_bag, reading_around_damage
from terrain_mapping.bag.typestore import project_typestore
from terrain_mapping.bag.writer import BagWriter
from terrain_mapping.cli import main
from terrain_mapping.domain.errors import BagError
from terrain_mapping.run.closed_loop import build_world
from terrain_mapping.run.replay import replay_bag, scenario_from_bag

from .. import bag_topics
from ..helpers import run_lockstep_graph, small_scenario_fixtures
from .cli_process import read_whole_bag

scenario, terrain = small_scenario_fixtures()


@pytest.fixture(scope="module")
def recorded(scenario, terrain, tmp_path_factory):
    return run_lockstep_graph(scenario, terrain, tmp_path_factory.mktemp("recorded"))


@pytest.fixture
def bag_copy(recorded, tmp_path) -> Path:
    dst = tmp_path / "bag"
    shutil.copytree(recorded.bag_dir, dst)
    return dst


def _mcap(bag: Path) -> Path:
    return next(bag.glob("*.mcap"))


def _chunks_of(bag: Path, topic: str) -> list:
    """The chunk indexes (from the MCAP summary) of the chunks holding ``topic``, in time order."""
    with open(_mcap(bag), "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    cid = next(c.id for c in summary.channels.values() if c.topic == topic)
    return sorted((ci for ci in summary.chunk_indexes if cid in ci.message_index_offsets),
                  key=lambda ci: ci.message_start_time)


def _flip(path: Path, offset: int, n: int = 4) -> None:
    data = bytearray(path.read_bytes())
    for i in range(offset, offset + n):
        data[i] ^= 0xFF
    path.write_bytes(bytes(data))


def test_every_chunk_carries_a_crc_that_the_mcap_library_verifies(recorded):
    with open(_mcap(recorded.bag_dir), "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None and summary.chunk_indexes
    assert sum(1 for _ in StreamReader(str(_mcap(recorded.bag_dir)), validate_crcs=True).records) > 0
    check = check_bag(recorded.bag_dir)
    assert check.ok and check.chunks_without_crc == 0
    assert check.chunks_checked == len(summary.chunk_indexes) == sum(recorded.message_counts.values())


def test_flipped_bytes_in_a_scan_are_named_and_refused_or_skipped(bag_copy, recorded, scenario, terrain):
    chunk = _chunks_of(bag_copy, bag_topics.RADAR_SCAN)[5]  # scan 5
    _flip(_mcap(bag_copy), chunk.chunk_start_offset + chunk.chunk_length // 2)

    check = check_bag(bag_copy)
    assert not check.ok and check.skippable and len(check.damage) == 1
    text = check.describe()
    rel = (chunk.message_start_time - check.start_ns) / 1e9
    assert bag_topics.RADAR_SCAN in text and "CRC" in text and f"{rel:.3f} s" in text, text

    # Reading the messages is refused before any is read, naming the topic and time ...
    reader = open_bag(bag_copy)
    try:
        with pytest.raises(DamagedBagError, match=f"{bag_topics.RADAR_SCAN} at {rel:.3f} s"):
            reader.messages()
    finally:
        reader.close()
    # ... or it reads around the damage: every other message, the counts saying so.
    read = read_whole_bag(bag_copy, skip_damaged=True)
    assert read == recorded.message_counts | {bag_topics.RADAR_SCAN: scenario.scans - 1}

    # The replay (as `terrain-mapping replay --skip-damaged` runs it) leaves out just that scan.
    world = build_world(scenario, terrain=terrain)
    with reading_around_damage():
        record = replay_bag(bag_copy, scenario_from_bag(bag_copy), world=world)
    assert [s.scan_id for s in record.scans] == [k for k in range(scenario.scans) if k != 5]


def test_the_replay_command_refuses_a_damaged_bag_or_replays_the_rest(bag_copy, tmp_path, capsys, caplog):
    chunk = _chunks_of(bag_copy, bag_topics.RADAR_SCAN)[3]
    _flip(_mcap(bag_copy), chunk.chunk_start_offset + chunk.chunk_length - 40)

    assert main(["replay", str(bag_copy), "--out", str(tmp_path / "refused")]) == 2
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.startswith("terrain-mapping: error:")]
    assert len(lines) == 1 and "damaged" in lines[0] and bag_topics.RADAR_SCAN in lines[0], err
    assert "--skip-damaged" in lines[0] and "Traceback" not in err
    assert not (tmp_path / "refused" / "metrics.json").exists()

    out = tmp_path / "skipped"
    assert main(["replay", str(bag_copy), "--out", str(out), "--skip-damaged"]) == 0
    metrics = yaml.safe_load((out / "metrics.json").read_text())
    assert metrics["scans"] == 23
    assert "skipping a damaged part" in caplog.text and bag_topics.RADAR_SCAN in caplog.text


def test_a_damaged_index_or_an_unclosed_bag_is_named_as_such(bag_copy, tmp_path):
    # The summary holds the index of the chunks: damage there cannot be read around.
    mcap = _mcap(bag_copy)
    data = mcap.read_bytes()
    (summary_start,) = struct.unpack_from("<Q", data, len(data) - 8 - 20)
    _flip(mcap, summary_start + 40, 2)
    with pytest.raises(DamagedBagError, match="index"):
        open_bag(bag_copy)

    # A recording killed before it closed its bag: no metadata.yaml, no MCAP summary.
    cut = tmp_path / "cut"
    cut.mkdir()
    (cut / "cut.mcap").write_bytes(data[: len(data) // 2])
    with pytest.raises(BagError, match="never closed"):
        open_bag(cut)
    with pytest.raises(BagError, match="not closed"):
        open_bag(cut / "cut.mcap")


def test_a_foreign_type_on_the_scan_topic_is_a_clear_error(recorded, tmp_path, capsys):
    """A bag whose /radar/scan holds PointCloud2 messages (someone's lidar): refused, naming both types."""
    bag = tmp_path / "foreign"
    writer = BagWriter(bag)
    writer.open()
    conn = writer.add_connection(
        bag_topics.RADAR_SCAN, "sensor_msgs/msg/PointCloud2", typestore=project_typestore()
    )
    reader = open_bag(recorded.bag_dir)
    try:
        points = [c for c in reader.connections if c.topic == bag_topics.RADAR_POINTS]
        for _c, t, raw in reader.messages(connections=points):
            writer.write(conn, t, raw)
    finally:
        reader.close()
        writer.close()
    assert check_bag(bag).ok  # the bag itself is sound: only its type is foreign

    with pytest.raises(BagError, match="carries sensor_msgs/msg/PointCloud2, not terrain_mapping_msgs"):
        open_bag(bag)
    config = tmp_path / "scenario.yaml"
    config.write_text(yaml.safe_dump(scenario_from_bag(recorded.bag_dir).resolved()))
    assert main(["replay", str(bag), "--out", str(tmp_path / "o"), "--config", str(config)]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and bag_topics.RADAR_SCAN in err and "PointCloud2" in err, err
