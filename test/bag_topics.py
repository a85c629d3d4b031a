"""The graph's topics by the names a run in the root namespace records them under (``/radar/scan``).

The nodes name their topics relative to their namespace (:mod:`terrain_mapping.ros.topics`); bags,
recorder counts and a run's ``message_counts`` hold the resolved names. Same attribute names as the
topics module, so a test reads ``bag_topics.RADAR_SCAN`` where it means the recorded name.
"""

from __future__ import annotations

from terrain_mapping.ros import topics

RADAR_SCAN, RADAR_POINTS, MAPPER_STATS, GRID_UPDATES, ELEVATION, AZIMUTH_COMMAND, CLOCK, DIAGNOSTICS = (
    topics.resolved((topics.RADAR_SCAN, topics.RADAR_POINTS, topics.MAPPER_STATS, topics.GRID_UPDATES,
                     topics.ELEVATION, topics.AZIMUTH_COMMAND, topics.CLOCK, topics.DIAGNOSTICS))
)
GRID_MAP, TF, TF_STATIC, AIRCRAFT_FIX = topics.resolved(
    (topics.GRID_MAP, topics.TF, topics.TF_STATIC, topics.AIRCRAFT_FIX)
)
#: Every topic of the graph and its type, as recorded.
TOPIC_TYPES = topics.topic_types()
PER_SCAN_TOPICS = topics.resolved(topics.PER_SCAN_TOPICS)
#: The per-scan topics a lockstep run waits for (the best-effort clouds are not among them).
RELIABLE_PER_SCAN_TOPICS = topics.resolved(
    t for t in topics.PER_SCAN_TOPICS if t not in topics.BEST_EFFORT_TOPICS
)
