"""A tracking store's outages as the processes of a job or a sweep see them: one warning when a store goes
away and one when it answers again, whichever of them sees it first.

The spools of a process (:mod:`uavexp.tracking.spool`) share what they know of each store (by tracking URI); the
processes of a sweep (its driver and its jobs, under the basic, joblib, Ray or submitit launcher) share it
through a folder they are given, ``notes`` (the sweep's ``.tracking/``), one file per store while it is away,
made by the first to see it go and removed by the first to see it back.

Example:
    >>> import tempfile
    >>> notes = Path(tempfile.mkdtemp())
    >>> outage_began("http://127.0.0.1:9", notes), outage_began("http://127.0.0.1:9", notes)
    (True, False)
    >>> known_away("http://127.0.0.1:9", notes), outage_ended("http://127.0.0.1:9", notes) is not None
    (True, True)
    >>> outage_ended("http://127.0.0.1:9", notes), known_away("http://127.0.0.1:9", notes)
    (None, False)
"""

from __future__ import annotations

import hashlib
import os
import re
import time
from pathlib import Path

#: What an unreachable store looks like from MLflow's client (HTTP through ``requests``, or SQLite).
_TRANSIENT = re.compile(
    r"Max retries exceeded|Connection refused|Connection aborted|Connection reset|RemoteDisconnected|"
    r"timed out|NewConnectionError|error code (502|503|504)|TEMPORARILY_UNAVAILABLE|database is locked"
)


def transient(error: BaseException) -> bool:
    """Whether ``error`` (from an MLflow call) says the store is unreachable for now, not that the call is wrong."""
    return bool(_TRANSIENT.search(f"{type(error).__name__}: {error}"))


#: When each store (by tracking URI) went away, as this process knows it: wall-clock seconds.
_AWAY: dict[str, float] = {}


def _note(notes: Path | None, uri: str) -> Path | None:
    return None if notes is None else Path(notes) / f"outage-{hashlib.sha1(uri.encode()).hexdigest()[:12]}"


def outage_began(uri: str, notes: Path | None = None) -> bool:
    """Record that store ``uri`` does not answer; whether this is the first to see it (the one to say so), in
    this process and among the processes sharing the folder ``notes``."""
    if uri in _AWAY:
        return False
    _AWAY[uri] = time.time()
    note = _note(notes, uri)
    if note is None:
        return True
    note.parent.mkdir(parents=True, exist_ok=True)
    try:
        fd = os.open(note, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
    except FileExistsError:  # another process saw it first
        try:
            _AWAY[uri] = float(note.read_text() or _AWAY[uri])
        except (OSError, ValueError):
            pass
        return False
    with os.fdopen(fd, "w") as f:
        f.write(f"{_AWAY[uri]}\n")
    return True


def outage_ended(uri: str, notes: Path | None = None) -> float | None:
    """Record that store ``uri`` answers again; how long it was away, if this is the first to see it come
    back (the one to say so), else None."""
    since = _AWAY.pop(uri, None)
    note = _note(notes, uri)
    if note is not None:
        try:
            text = note.read_text()
            note.unlink()
        except (FileNotFoundError, NotADirectoryError):
            return None  # another process said it (or nobody saw it go)
        try:
            since = float(text) if since is None else since
        except ValueError:
            since = time.time() if since is None else since
    return None if since is None else time.time() - since


def known_away(uri: str, notes: Path | None = None) -> bool:
    """Whether store ``uri`` was seen away and not seen back (by this process, or in the folder ``notes``)."""
    note = _note(notes, uri)
    return uri in _AWAY or (note is not None and note.exists())
