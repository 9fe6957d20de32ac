"""``python -m teleimpedance.msggen``: see :mod:`teleimpedance.msggen.cli`."""

from __future__ import annotations

import sys

from teleimpedance.msggen.cli import main

if __name__ == "__main__":
    sys.exit(main(prog="python -m teleimpedance.msggen"))
