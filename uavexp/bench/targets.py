"""The speed targets and the one table that says where each stands, written by the benchmarks themselves.

Each :class:`Target` names what it bounds, the bound and the command that measures it. A benchmark run with
``--record`` (``uavexp-bench env --record``, ...) writes its measurement into the "Targets" table of
BENCHMARKS.md (between the ``<!-- targets -->`` markers), with the machine and the date; the status ("met",
"not met") is computed here from the measurement and the bound, never written by hand, and
``tests/bench/test_targets.py`` checks that the committed table is what :func:`render` makes of its own
measurements.

Example:
    >>> t = TARGETS["guided_env"]
    >>> t.status(0.55), t.status(0.2)
    ('met', 'not met')
    >>> t.show(0.2)
    '20% of lookahead'
"""

from __future__ import annotations

import dataclasses
import datetime
import re
from collections.abc import Mapping
from pathlib import Path

BEGIN, END = "<!-- targets: written by `uavexp-bench ... --record`; do not edit by hand -->", "<!-- /targets -->"
HEADER = ["target", "status", "measured", "machine", "date", "command"]


@dataclasses.dataclass(frozen=True)
class Target:
    """One speed target: ``text`` says it, ``bound`` is the threshold of the measured number, ``at_least``
    whether the number must reach it (a ratio, a rate) or stay under it (seconds); ``unit`` formats the number
    (a Python format with ``{v}``)."""

    text: str
    bound: float
    at_least: bool
    unit: str
    command: str

    def status(self, value: float | None) -> str:
        """The status of the measured ``value``: "met", "not met", or "not measured" when there is none."""
        if value is None:
            return "not measured"
        return "met" if (value >= self.bound if self.at_least else value <= self.bound) else "not met"

    def show(self, value: float) -> str:
        """The measured ``value`` as the table prints it."""
        return self.unit.format(v=value)


#: Every target, by key (the key a benchmark records under). The order is the table's.
TARGETS: dict[str, Target] = {
    "batched_env": Target(
        "batched env ≥ 30× the sync vector env (64 worlds, 10 obstacles)", 30.0, True, "{v:.1f}×", "uavexp-bench env"
    ),
    "guided_env": Target(
        "the guided env ≥ 50% of the lookahead env's batched steps/s (64 worlds, 10 obstacles)",
        0.5,
        True,
        "{v:.0%} of lookahead",
        "uavexp-bench env --observations lookahead guided --obstacles 10",
    ),
    "ppo_vs_sb3": Target(
        "uavexp's PPO ≥ 6× SB3's PPO on a DummyVecEnv (2 torch threads)",
        6.0,
        True,
        "{v:.2f}×",
        "uavexp-bench train --torch-threads 2",
    ),
    "time_to_target": Target(
        "90% completion at 5 obstacles within 60 s of training (median of 3 seeds)",
        60.0,
        False,
        "{v:.1f} s",
        "uavexp-bench time-to-target",
    ),
    "protocol": Target(
        "the shipped policy's 3 × 1000 episodes ≤ 10 s in process (load + evaluate)",
        10.0,
        False,
        "{v:.1f} s",
        "uavexp-bench protocol",
    ),
    "eval_command": Target(
        "`uavexp-eval` with its defaults ≤ 2× the imports of torch, SB3 and MLflow (medians)",
        2.0,
        False,
        "{v:.2f}×",
        "uavexp-bench protocol --command",
    ),
}


@dataclasses.dataclass(frozen=True)
class Measurement:
    """A recorded measurement of one target: the number, the machine and the date it was measured on."""

    value: float
    machine: str
    date: str


def render(measured: Mapping[str, Measurement]) -> str:
    """The Targets table (markdown, between its markers) of ``measured``: a row per target, in
    :data:`TARGETS`' order, its status computed from the measurement."""
    rows = []
    for key, t in TARGETS.items():
        m = measured.get(key)
        rows.append(
            [
                t.text,
                t.status(None if m is None else m.value),
                "" if m is None else f"{t.show(m.value)} <!-- {key}={m.value!r} -->",
                "" if m is None else m.machine,
                "" if m is None else m.date,
                f"`{t.command}`",
            ]
        )
    lines = ["| " + " | ".join(HEADER) + " |", "|---" * len(HEADER) + "|"]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return "\n".join([BEGIN, *lines, END])


_VALUE = re.compile(r"<!-- (\w+)=([^ ]+) -->")


def read(text: str) -> dict[str, Measurement]:
    """The measurements in the Targets table of ``text`` (a BENCHMARKS.md); ValueError when it has no table."""
    start, stop = text.find(BEGIN), text.find(END)
    if start < 0 or stop < start:
        raise ValueError(f"no Targets table (between {BEGIN!r} and {END!r})")
    measured = {}
    for line in text[start:stop].splitlines()[3:]:
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        found = _VALUE.search(cells[2]) if len(cells) == len(HEADER) else None
        if found:
            measured[found.group(1)] = Measurement(float(found.group(2)), cells[3], cells[4])
    return measured


def record(path: Path, values: Mapping[str, float]) -> None:
    """Write ``values`` (target key -> measured number) into the Targets table of ``path``, with this
    machine and today's date; the other rows stay as they are."""
    unknown = sorted(set(values) - set(TARGETS))
    if unknown:
        raise ValueError(f"unknown targets {unknown}: valid are {', '.join(TARGETS)}")
    text = path.read_text()
    measured = read(text)
    today = datetime.date.today().isoformat()
    from uavexp.tracking.provenance import machine as cpu_of

    cpu = cpu_of()
    measured.update({k: Measurement(float(v), cpu, today) for k, v in values.items()})
    start, stop = text.find(BEGIN), text.find(END) + len(END)
    path.write_text(text[:start] + render(measured) + text[stop:])


def report(path: Path | None, values: Mapping[str, float]) -> None:
    """Print each measured target's status (a line each); with ``path``, :func:`record` them there too."""
    if path is not None:
        record(path, values)
    for key, value in values.items():
        t = TARGETS[key]
        print(f"target: {t.text}: {t.show(value)}, {t.status(value)}" + (f" (recorded in {path})" if path else ""))
