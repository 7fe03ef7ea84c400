"""``uavexp-bench``: throughput benchmarks of the env, PPO training and evaluation, one module per sub-command.

``uavexp-bench --help`` lists the sub-commands; :mod:`uavexp.bench.cli` parses them and imports a benchmark's
module only when it runs, so importing this package stays light.
"""

from __future__ import annotations

from uavexp.bench.cli import main

__all__ = ["main"]
