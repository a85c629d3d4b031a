"""Render a recorded bag's last GridMap (elevation) and its TF tree as PNGs.

    python scripts/render_bag_views.py out/demo/bag --out out/demo/figures

writes ``grid_map_elevation.png`` and ``tf_tree.png`` (see :mod:`terrain_mapping.report.bag_views`).
"""

from __future__ import annotations

import argparse
import sys

from terrain_mapping.domain.errors import TerrainMappingError
from terrain_mapping.report.bag_views import render_bag_views


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("bag", help="rosbag2 directory or .mcap file")
    parser.add_argument("--out", required=True, help="folder for the PNGs")
    args = parser.parse_args(argv)
    try:
        written = render_bag_views(args.bag, args.out)
    except TerrainMappingError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    for path in written:
        print(path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
