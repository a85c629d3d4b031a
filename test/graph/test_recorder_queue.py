"""The recorder's queues: a recorder that lags behind its publishers catches up without losing a message.

The lockstep loop never waits for the recorder, so on a busy machine the recorder's executor may fall
behind the graph; a keep-last reader then overwrites its oldest messages, reliable or not.
"""

from __future__ import annotations

from rclpy.duration import Duration
from rclpy.node import Node
from std_msgs.msg import String

from terrain_mapping.bag.reader import open_bag
from terrain_mapping.graph.recorder import BagRecorder
from terrain_mapping.ros import topics

from ..ros_helpers import ros_session, spin_until

STRING = "std_msgs/msg/String"


def test_a_recorder_that_lags_far_behind_a_per_scan_and_a_latched_topic_records_every_message(tmp_path):
    # stand-ins (absolute names, as the recorder counts them): any per-scan topic, a latched one
    per_scan, latched = topics.resolved((topics.AIRCRAFT_FIX, topics.ELEVATION))
    lag = {per_scan: 3 * topics.HISTORY_DEPTH, latched: 5}  # well past each publisher's own history
    with ros_session() as (context, executor):
        node = Node("recorder", context=context)
        executor.add_node(node)
        recorder = BagRecorder(node, tmp_path / "bag", topics=dict.fromkeys(lag, STRING), log_time="wall")
        talker = Node("talker", context=context)  # never spun: publishing needs no executor
        pubs = {t: talker.create_publisher(String, t, topics.qos_for_topic(t)) for t in lag}
        assert spin_until(executor, lambda: all(p.get_subscription_count() > 0 for p in pubs.values()))
        # Everything is sent, and acknowledged by the recorder's DDS reader, before the recorder's
        # executor takes a single message: a recorder stalled for that long.
        for topic, n in lag.items():
            for i in range(n):
                pubs[topic].publish(String(data=f"{topic} {i}"))
        for pub in pubs.values():
            assert pub.wait_for_all_acked(Duration(seconds=10))
        assert spin_until(executor, lambda: all(recorder.counts[t] >= n for t, n in lag.items()),
                          timeout_s=5), recorder.counts
        recorder.close()
    reader = open_bag(tmp_path / "bag", expected_types={})
    try:
        got = [reader.deserialize(raw, c.msgtype).data for c, _t, raw in reader.messages()]
    finally:
        reader.close()
    for topic, n in lag.items():
        assert [g for g in got if g.startswith(f"{topic} ")] == [f"{topic} {i}" for i in range(n)]
