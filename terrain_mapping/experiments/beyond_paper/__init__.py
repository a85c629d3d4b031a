"""Experiments beyond the paper: our ``fuse`` rule against the paper's ``replace``, and the change regions.

``fuse`` (does the map do no harm, and repair?) and ``changes`` (does it repair the terrain that changed,
and nothing else, against the bounds of the evidence in ``change_oracles``); ``prose_fuse`` and
``prose_changes`` write their claims in docs/results.md.
"""

__all__: list[str] = []
