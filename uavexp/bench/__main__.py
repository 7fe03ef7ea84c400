"""``python -m uavexp.bench``: the same as the ``uavexp-bench`` command (``python -m uavexp.bench --help``)."""

from __future__ import annotations

from uavexp.bench.cli import main

if __name__ == "__main__":
    raise SystemExit(main())
