"""PostgreSQL for the tests: a throwaway cluster of the machine's PostgreSQL server binaries, and MLflow's
basic-auth server on it (tests/tracking/test_team.py).

:class:`Postgres` runs ``initdb`` in a new temporary folder and starts the cluster on 127.0.0.1 and a free
port (no Unix socket), with a password of its own for its superuser. ``pg_ctl start -w`` returns once the
server accepts connections (it waits for the server's own "ready" mark in ``postmaster.pid``), or fails with
the server's log.

The binaries: ``initdb`` on PATH, else Debian's ``/usr/lib/postgresql/<version>/bin`` (the newest), which the
``postgresql`` package installs off PATH (``.ci/run`` installs it where ``initdb`` is missing).

Root: ``initdb`` and ``postgres`` refuse to run as root. Under root (CI's machines run everything as root),
they run as the unprivileged user ``nobody`` (else ``postgres``): each command is started by Python's
``subprocess`` with ``user=``, ``group=`` and no supplementary groups (no ``sudo``, ``su`` or ``runuser``
needed), in a temporary folder that this user owns, made in a directory every user can enter (``/tmp``
when the temporary directory is private). Under any other user they run as that user.
"""

from __future__ import annotations

import contextlib
import os
import pwd
import re
import secrets
import shutil
import stat
import subprocess
import tempfile
import time
from pathlib import Path
from typing import Any

from runner_helpers import free_port

#: The user the cluster runs as under root, the first that exists.
UNPRIVILEGED = ("nobody", "postgres")


def _version(path: Path) -> tuple[int, ...]:
    return tuple(int(n) for n in re.findall(r"\d+", path.parent.parent.name)) or (0,)


def pg_bin() -> Path | None:
    """The folder of PostgreSQL's server binaries (``initdb``, ``pg_ctl``, ``postgres``), or None."""
    found = shutil.which("initdb")
    if found:
        return Path(found).resolve().parent  # a link into the version's folder, where pg_ctl and postgres are too
    debian = sorted(Path("/usr/lib/postgresql").glob("*/bin/initdb"), key=_version)
    return debian[-1].parent if debian else None


def _runner() -> dict[str, Any]:
    """The ``subprocess`` arguments that run a command as a user PostgreSQL accepts: none unless this is root."""
    if os.geteuid() != 0:
        return {}
    for name in UNPRIVILEGED:
        with contextlib.suppress(KeyError):
            user = pwd.getpwnam(name)
            return {"user": user.pw_uid, "group": user.pw_gid, "extra_groups": []}
    raise RuntimeError(f"running as root, and none of the users {UNPRIVILEGED} exists to run PostgreSQL")


def _open_to_all(directory: Path) -> bool:
    """Whether every user can enter ``directory`` (each folder on its path has the others' x bit)."""
    return all(p.stat().st_mode & stat.S_IXOTH for p in [directory, *directory.parents])


class Postgres:
    """A PostgreSQL cluster on 127.0.0.1 and a free port, of superuser ``mlflow`` with a random password;
    :meth:`stop` takes it down and removes its folder."""

    user = "mlflow"

    def __init__(self, bin_dir: Path) -> None:
        self.bin = bin_dir
        self.password = secrets.token_urlsafe(16)
        self.as_user = _runner()
        base = Path(tempfile.gettempdir())
        if self.as_user and not _open_to_all(base):
            base = Path("/tmp")
        self.tmp = Path(tempfile.mkdtemp(prefix="uavexp-pg-", dir=base))
        if self.as_user:
            os.chown(self.tmp, self.as_user["user"], self.as_user["group"])
        self.data, self.log = self.tmp / "data", self.tmp / "server.log"
        self.port = 0
        try:
            self._init()
            self._start()
        except BaseException:
            self.stop()
            raise

    def _run(self, *args: str, timeout: float = 120) -> subprocess.CompletedProcess:
        env = {"PATH": os.environ.get("PATH", "/usr/bin:/bin"), "LC_ALL": "C", "TZ": "UTC"}
        return subprocess.run(
            [str(self.bin / args[0]), *args[1:]],
            cwd=self.tmp,
            env=env,
            capture_output=True,
            text=True,
            timeout=timeout,
            check=False,
            **self.as_user,
        )

    def _init(self) -> None:
        pwfile = self.tmp / "pwfile"
        pwfile.write_text(self.password + "\n")
        if self.as_user:
            os.chown(pwfile, self.as_user["user"], self.as_user["group"])
        done = self._run(
            "initdb",
            "-D",
            str(self.data),
            "-U",
            self.user,
            f"--pwfile={pwfile}",
            "--auth=scram-sha-256",
            "--encoding=UTF8",
            "--locale=C",
            "--no-sync",
        )
        pwfile.unlink()
        assert done.returncode == 0, f"initdb failed:\n{done.stdout}\n{done.stderr}"

    def _start(self, tries: int = 3) -> None:
        """``pg_ctl start -w`` on a free port (another one if something took it meanwhile)."""
        conf = self.data / "postgresql.conf"
        base = conf.read_text()
        for attempt in range(tries):
            self.port = free_port()
            settings = {
                "listen_addresses": "'127.0.0.1'",
                "port": str(self.port),
                "unix_socket_directories": "''",  # Debian's default, /var/run/postgresql, is root's
                "fsync": "off",  # a throwaway cluster: speed over durability
                "synchronous_commit": "off",
                "full_page_writes": "off",
            }
            conf.write_text(base + "".join(f"\n{k} = {v}" for k, v in settings.items()) + "\n")
            done = self._run("pg_ctl", "-D", str(self.data), "-l", str(self.log), "-w", "-t", "60", "start")
            if done.returncode == 0:
                return
            log = self.log.read_text() if self.log.exists() else ""
            if "could not bind" not in log or attempt == tries - 1:
                raise AssertionError(f"PostgreSQL did not start:\n{done.stdout}\n{done.stderr}\n{log[-3000:]}")

    def url(self, database: str) -> str:
        """The SQLAlchemy URI of ``database`` (for the MLflow server's own use: it holds the password)."""
        return f"postgresql+psycopg2://{self.user}:{self.password}@127.0.0.1:{self.port}/{database}"

    def connect(self, database: str = "postgres") -> Any:
        import psycopg2  # the `team` extra

        return psycopg2.connect(
            host="127.0.0.1", port=self.port, user=self.user, password=self.password, dbname=database
        )

    def create_database(self, name: str) -> None:
        conn = self.connect()
        try:
            conn.autocommit = True  # CREATE DATABASE runs outside a transaction
            with conn.cursor() as cur:
                cur.execute(f'CREATE DATABASE "{name}"')
        finally:
            conn.close()

    def query(self, database: str, sql: str, *args: Any) -> list[tuple]:
        conn = self.connect(database)
        try:
            with conn.cursor() as cur:
                cur.execute(sql, args)
                return list(cur.fetchall())
        finally:
            conn.close()

    def stop(self) -> None:
        if (self.data / "postmaster.pid").exists():
            self._run("pg_ctl", "-D", str(self.data), "-m", "fast", "-w", "-t", "60", "stop")
        t0 = time.time()
        while (self.data / "postmaster.pid").exists() and time.time() - t0 < 30:
            time.sleep(0.1)
        shutil.rmtree(self.tmp, ignore_errors=True)
