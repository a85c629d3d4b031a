"""The committed example bag still opens, holds the graph's topics, and replays deterministically.

It predates /diagnostics, the GridMap, the TF tree and the fix, and RadarScan's map origin: it replays
with the origin unknown (accepted).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from terrain_mapping.bag.reader import open_bag
from terrain_mapping.run.closed_loop import build_world
from terrain_mapping.run.replay import replay_bag, scenario_from_bag

from .. import bag_topics

BAG = Path(__file__).resolve().parents[2] / "bags" / "jacksboro_small"


def test_the_example_bag_holds_every_topic_of_the_graph_with_one_message_per_scan():
    reader = open_bag(BAG)
    try:
        counts = {c.topic: c.msgcount for c in reader.connections}
        types = {c.topic: c.msgtype for c in reader.connections}
    finally:
        reader.close()
    # The bag was recorded before these topics existed: it holds every other topic of the graph.
    added_since = {bag_topics.DIAGNOSTICS, bag_topics.GRID_MAP, bag_topics.TF, bag_topics.TF_STATIC,
                   bag_topics.AIRCRAFT_FIX}
    recorded_then = {t: ty for t, ty in bag_topics.TOPIC_TYPES.items() if t not in added_since}
    assert set(counts) == set(recorded_then) and types == recorded_then
    for topic in set(bag_topics.PER_SCAN_TOPICS) - added_since:
        assert counts[topic] == 24, topic
    with open(next(BAG.glob("*.mcap")), "rb") as f:
        decoded = sum(1 for _ in make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages())
    assert decoded == sum(counts.values())


def test_the_example_bag_replays_deterministically_through_both_rules():
    scenario = scenario_from_bag(BAG)
    assert scenario.scans == 24 and scenario.terrain["source"] == "sample:jacksboro"
    world = build_world(scenario)
    first = replay_bag(BAG, scenario, world=world)
    second = replay_bag(BAG, scenario, world=build_world(scenario, world.terrain))
    assert len(first.scans) == len(second.scans) == 24 and first.skipped == {}
    assert [s.stats.cells_updated for s in first.scans] == [s.stats.cells_updated for s in second.scans]
    rows1, cols1, _, new1 = first.all_updates()
    rows2, cols2, _, new2 = second.all_updates()
    assert np.array_equal(rows1, rows2) and np.array_equal(cols1, cols2) and np.array_equal(new1, new2)
    fuse = scenario.with_overrides(mapper={"update_rule": "fuse"})
    fused = replay_bag(BAG, fuse, world=build_world(fuse, world.terrain))
    assert len(fused.scans) == 24 and sum(s.stats.cells_updated for s in fused.scans) > 0
    assert np.isfinite(fused.final_map(world.terrain.preload)).all()
