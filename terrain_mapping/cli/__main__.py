"""``python -m terrain_mapping.cli``: the ``terrain-mapping`` command."""

import sys

from terrain_mapping.cli import main

sys.exit(main())
