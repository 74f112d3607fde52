"""The writer lock of a results file: ``OUT.h5.lock`` beside it, held while a sweep writes.

The lock is an advisory ``flock`` on the lock file, held by the writing process for as long as
it has the results file open; the kernel drops it when the process dies in any way (SIGKILL,
the OOM killer included), so "the lock can be taken" means "no live process is writing". The
file also names the writer (pid, host, start time) for the messages. Where ``flock`` is not
supported (some network file systems) the pid is checked instead: alive on this host means
live; a lock file from another host is refused with a hint to remove it once that sweep is gone.

A writer takes the lock before it touches the results file (create, ``--overwrite``,
``--resume``) and removes the lock file when it closes; a lock file left behind names a dead
writer, whose file the next ``--resume`` repairs (``superblock.clear_status_flags``).
"""

from __future__ import annotations

import errno
import json
import os
import socket
import time
from dataclasses import dataclass
from pathlib import Path

try:  # POSIX; elsewhere only the pid check is made
    import fcntl
except ImportError:  # pragma: no cover - not POSIX
    fcntl = None


_NO_FLOCK = (errno.ENOLCK, errno.EOPNOTSUPP, errno.ENOSYS, errno.EINVAL)


class LockedError(Exception):
    """A live writer holds the lock (the message is one line, naming it)."""


@dataclass(frozen=True)
class Holder:
    """Who wrote a lock file."""

    pid: int | None
    host: str
    since: str

    def describe(self) -> str:
        since = f", since {self.since}" if self.since else ""
        return f"pid {self.pid} on {self.host or '?'}{since}"


def lock_path(path: str | Path) -> Path:
    path = Path(path)
    return path.with_name(path.name + ".lock")


def read_holder(path: str | Path) -> Holder | None:
    """The writer named by ``path``'s lock file (None if there is none or it is unreadable)."""
    try:
        raw = lock_path(path).read_text()
        data = json.loads(raw) if raw.strip() else {}
    except (OSError, ValueError):
        return None
    if not isinstance(data, dict):
        return None
    pid = data.get("pid")
    return Holder(
        pid=pid if isinstance(pid, int) else None,
        host=str(data.get("host", "")),
        since=str(data.get("since", "")),
    )


def _pid_alive(pid: int | None) -> bool:
    if pid is None or pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # exists, owned by someone else
        return True
    return True


def holder_alive(holder: Holder | None) -> bool | None:
    """Whether the named writer still runs: True/False on this host, None on another one."""
    if holder is None:
        return False
    if holder.host and holder.host != socket.gethostname():
        return None
    return _pid_alive(holder.pid)


def live_writer(path: str | Path) -> Holder | None:
    """The live writer of ``path`` if there is one (for readers and messages; it takes no lock,
    so it can never get in a writer's way)."""
    holder = read_holder(path)
    alive = holder_alive(holder)
    if holder is not None and alive is not False and holder.pid != os.getpid():
        return holder
    return None


class WriterLock:
    """``with WriterLock(path) as lock:`` or ``acquire()``/``release()``; see the module doc."""

    def __init__(self, path: str | Path):
        self.target = Path(path)
        self.path = lock_path(path)
        self._fd: int | None = None
        self.previous: Holder | None = None  # a dead writer's lock file, found on acquiring

    @property
    def held(self) -> bool:
        return self._fd is not None

    def acquire(self) -> WriterLock:
        if self._fd is not None:
            return self
        for _ in range(20):  # only a racing unlink makes it go round again
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
            try:
                if not self._lock(fd):
                    holder = read_holder(self.target)
                    who = holder.describe() if holder else "another process"
                    raise LockedError(
                        f"{self.target} is being written by a running sweep ({who}); nothing "
                        "was changed. Wait for it to finish or stop it first"
                    )
                st, now = os.fstat(fd), _stat(self.path)
                if now is None or (now.st_ino, now.st_dev) != (st.st_ino, st.st_dev):
                    os.close(fd)  # the holder removed the file after we opened it: retry
                    continue
            except BaseException:
                if self._fd is None:
                    os.close(fd)
                raise
            self.previous = read_holder(self.target)
            payload = json.dumps(
                {
                    "pid": os.getpid(),
                    "host": socket.gethostname(),
                    "since": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
                }
            )
            os.ftruncate(fd, 0)
            os.pwrite(fd, payload.encode(), 0)
            self._fd = fd
            return self
        raise LockedError(f"could not take the writer lock {self.path} (it keeps changing)")

    def _lock(self, fd: int) -> bool:
        """True if this process now holds the lock, False if a live writer does."""
        if fcntl is not None:
            for attempt in range(3):  # a reader's probe (probe_writer) holds it for microseconds
                try:
                    fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                    return True
                except BlockingIOError:
                    if attempt == 2:
                        return False
                    time.sleep(0.05)
                except OSError as exc:
                    if exc.errno not in _NO_FLOCK:
                        raise
                    break
        # No flock here: decide from the pid the lock file names.
        holder = read_holder(self.target)
        alive = holder_alive(holder)
        if alive is None:
            raise LockedError(
                f"{self.target} has a writer lock from host {holder.host} (pid {holder.pid}) "
                f"that cannot be checked from here; if that sweep is gone, remove {self.path}"
            )
        return not alive or holder.pid == os.getpid()

    def release(self) -> None:
        fd, self._fd = self._fd, None
        if fd is None:
            return
        try:
            self.path.unlink()  # while still locked: a waiting process re-checks the inode
        except FileNotFoundError:
            pass
        finally:
            os.close(fd)

    def __enter__(self):
        return self.acquire()

    def __exit__(self, *exc):
        self.release()


def probe_writer(path: str | Path) -> Holder | None:
    """The live writer holding ``path``'s lock, or None; takes nothing away (the lock file of a
    dead writer is left for the resume to report). For an early refusal before anything runs."""
    lp = lock_path(path)
    try:
        fd = os.open(lp, os.O_RDONLY)
    except OSError:
        return None
    try:
        if fcntl is not None:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                fcntl.flock(fd, fcntl.LOCK_UN)
                return None
            except BlockingIOError:
                return read_holder(path) or Holder(None, "", "")
            except OSError as exc:
                if exc.errno not in _NO_FLOCK:
                    raise
        return live_writer(path)
    finally:
        os.close(fd)


def _stat(path: Path):
    try:
        return os.stat(path)
    except FileNotFoundError:
        return None
