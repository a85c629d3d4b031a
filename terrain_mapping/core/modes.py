"""The system's modes as types: which method maps, how the ``gmm`` method writes a cell, how scans are paced.

``Literal`` types rather than enums: the values are what users write in YAML and ROS parameters and what
``MapperStats`` carries as text, so a plain string of a checked set is the honest type. The tuples are the
same sets at run time (for validation and for ``choices`` of the config fields).
"""

from __future__ import annotations

from typing import Literal, get_args

__all__ = ["FUSE_ERROR_MODELS", "METHODS", "RUN_MODES", "SCAN_QUEUE_DEPTH", "UPDATE_RULES", "FuseErrorModel",
           "Method", "RunMode", "UpdateRule"]

#: Which method maps: the paper's GMM, or one of its Table 9 baselines.
Method = Literal["gmm", "averaging", "kmeans"]
#: How the ``gmm`` method writes a cell: the paper's ``replace`` or our ``fuse``.
UpdateRule = Literal["replace", "fuse"]
#: The ``fuse`` rule's error model: ``stated`` (σ_v and σ_h on the map's slope, gated evidence, a change test
#: with a per-cell false-alarm budget) or ``sigma_v`` (the rule before it, kept for comparison).
FuseErrorModel = Literal["stated", "sigma_v"]
#: How the radar paces its scans: after each command (``lockstep``) or at 4 Hz wall time (``realtime``).
RunMode = Literal["lockstep", "realtime"]

METHODS: tuple[Method, ...] = get_args(Method)
UPDATE_RULES: tuple[UpdateRule, ...] = get_args(UpdateRule)
RUN_MODES: tuple[RunMode, ...] = get_args(RunMode)
FUSE_ERROR_MODELS: tuple[FuseErrorModel, ...] = get_args(FuseErrorModel)

#: The mapper's queue of scans waiting to be processed, by run mode: a lockstep radar waits for each
#: scan's command, so nothing piles up and nothing may be lost; a realtime mapper that falls behind drops
#: scans (counted) rather than lag. ``terrain-mapping run`` sets it, and the launch file's mode files
#: (``config/mode_<mode>.yaml``) do the same.
SCAN_QUEUE_DEPTH: dict[RunMode, int] = {"lockstep": 1000, "realtime": 1}
