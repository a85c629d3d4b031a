"""The recorder's log times: the latest /clock, never decreasing, and what comes before the first tick."""

from __future__ import annotations

import time

from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from std_msgs.msg import String

from terrain_mapping.bag.reader import open_bag
from terrain_mapping.graph.recorder import BagRecorder
from terrain_mapping.ros import topics

from ..ros_helpers import ros_session, spin_until

CHATTER = "/chatter"
TOPICS = {topics.CLOCK: "rosgraph_msgs/msg/Clock", CHATTER: "std_msgs/msg/String"}
T0 = 1_735_689_600 * 10**9


class Talker:
    """Publishes /clock ticks and strings, each waited for until the recorder has it."""

    def __init__(self, context, executor, recorder: BagRecorder, *, clock: bool = True) -> None:
        self.node = Node("talker", context=context)
        executor.add_node(self.node)
        self.executor, self.recorder = executor, recorder
        self.chatter = self.node.create_publisher(String, CHATTER, topics.qos_for_topic(CHATTER))
        pubs = [self.chatter]
        if clock:
            self.clock = self.node.create_publisher(Clock, topics.CLOCK, topics.qos_for_topic(topics.CLOCK))
            pubs.append(self.clock)
        assert spin_until(executor, lambda: all(p.get_subscription_count() > 0 for p in pubs))

    def tick(self, ns: int) -> None:
        before = self.recorder.counts[topics.CLOCK]
        msg = Clock()
        msg.clock.sec, msg.clock.nanosec = divmod(ns, 10**9)
        self.clock.publish(msg)
        assert spin_until(self.executor, lambda: self.recorder.counts[topics.CLOCK] > before)

    def say(self, text: str, *, held: bool = False) -> None:
        before = self.recorder.counts[CHATTER] + self.recorder.held
        self.chatter.publish(String(data=text))
        assert spin_until(self.executor, lambda: self.recorder.counts[CHATTER] + self.recorder.held > before)
        assert (self.recorder.held > 0) == held


def _logged(bag_dir) -> list[tuple[str, int, str]]:
    reader = open_bag(bag_dir, expected_types={})
    try:
        out = []
        for conn, t, raw in reader.messages():
            msg = reader.deserialize(raw, conn.msgtype)
            out.append((conn.topic, t, msg.data if conn.topic == CHATTER else f"tick {msg.clock.sec}"))
        return out
    finally:
        reader.close()


def test_messages_are_logged_at_the_latest_tick_and_those_before_the_first_wait_for_it(tmp_path):
    with ros_session() as (context, executor):
        node = Node("recorder", context=context)
        executor.add_node(node)
        recorder = BagRecorder(node, tmp_path / "bag", topics=TOPICS)
        talk = Talker(context, executor, recorder)
        talk.say("early", held=True)
        talk.tick(T0 + 5 * 10**9)
        talk.say("at 5 s")
        talk.tick(T0 + 6 * 10**9)
        talk.say("at 6 s")
        talk.tick(T0 + 2 * 10**9)  # the clock steps back: the log time holds
        talk.say("still 6 s")
        recorder.close()
    s5, s6 = T0 + 5 * 10**9, T0 + 6 * 10**9
    assert _logged(tmp_path / "bag") == [
        (CHATTER, s5, "early"), (topics.CLOCK, s5, f"tick {s5 // 10**9}"), (CHATTER, s5, "at 5 s"),
        (topics.CLOCK, s6, f"tick {s6 // 10**9}"), (CHATTER, s6, "at 6 s"),
        (topics.CLOCK, s6, f"tick {(T0 + 2 * 10**9) // 10**9}"), (CHATTER, s6, "still 6 s"),
    ]


def test_messages_before_the_first_tick_are_logged_at_the_given_start(tmp_path):
    with ros_session() as (context, executor):
        node = Node("recorder", context=context)
        executor.add_node(node)
        recorder = BagRecorder(node, tmp_path / "bag", topics=TOPICS, start_time_ns=T0)
        talk = Talker(context, executor, recorder)
        talk.say("before the clock")
        talk.tick(T0 + 250_000_000)
        talk.say("after it")
        recorder.close()
    assert [(topic, t) for topic, t, _ in _logged(tmp_path / "bag")] == [
        (CHATTER, T0), (topics.CLOCK, T0 + 250_000_000), (CHATTER, T0 + 250_000_000)
    ]


def test_without_any_clock_the_log_times_are_receive_times(tmp_path):
    with ros_session() as (context, executor):
        node = Node("recorder", context=context)
        executor.add_node(node)
        recorder = BagRecorder(node, tmp_path / "bag", topics={CHATTER: "std_msgs/msg/String"})
        talk = Talker(context, executor, recorder, clock=False)  # no /clock in this graph
        before = time.time_ns()
        talk.say("a", held=True)
        talk.say("b", held=True)
        recorder.close()
        after = time.time_ns()
    logged = _logged(tmp_path / "bag")
    assert [d for _t, _ns, d in logged] == ["a", "b"]
    assert all(before <= t <= after for _t, t, _d in logged)
    assert recorder.log_time == "wall"
