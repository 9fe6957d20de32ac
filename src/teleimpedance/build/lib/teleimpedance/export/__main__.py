"""``python -m teleimpedance.export``: the same as ``teleimpedance-export``."""

from __future__ import annotations

import sys

from teleimpedance.export.cli import main

if __name__ == "__main__":
    sys.exit(main())
