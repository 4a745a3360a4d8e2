"""The output directory of a run: refuse to clobber, lock against a second writer, keep the past.

Rules (``docs/output.md``):

* a directory that already holds files is refused unless ``overwrite`` (``--overwrite`` /
  ``-seepage_overwrite``) or a restart into it is asked for;
* with ``overwrite`` the earlier run's files are moved to ``<dir>/previous/`` and deleted only
  once the new run has completed, so a run that fails never destroys a complete earlier one;
* a lock file ``<dir>/.sphpetsc.lock`` (pid, host, start time, command) stops a second run
  writing into the same directory; a stale lock (its process gone, same host) is taken over
  with a warning;
* a run that fails keeps everything it wrote.

Every method is collective: rank 0 touches the file system, the outcome is broadcast, and an
error is raised on every rank.
"""

from __future__ import annotations

import json
import logging
import os
import shutil
import socket
import sys
import time
from pathlib import Path
from typing import Any

from ..errors import InputError
from .common import _agree, _as_mpi4py, _run_checked

__all__ = ["OutputDirectory", "precheck", "LOCK_NAME", "PREVIOUS_NAME"]

log = logging.getLogger(__name__)

LOCK_NAME = ".sphpetsc.lock"
PREVIOUS_NAME = "previous"


def _status(path: Path) -> str | None:
    """The ``status`` of the run whose summary.json is in ``path`` (None: no summary)."""
    try:
        return str(json.loads((path / "summary.json").read_text()).get("status", "completed"))
    except (OSError, ValueError):
        return None


def _remove(path: Path) -> None:
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path)
    else:
        path.unlink(missing_ok=True)


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


class OutputDirectory:
    """Claim ``path`` for one run (collective).

    Parameters
    ----------
    comm
        mpi4py or petsc4py communicator.
    path
        The output directory (created if missing).
    overwrite
        Replace an earlier run (moved to ``previous/`` until this run completes).
    resume
        The run continues the one already in ``path`` (a restart): files are kept.
    """

    def __init__(self, comm: Any, path: str | os.PathLike[str], *, overwrite: bool = False,
                 resume: bool = False) -> None:
        self.comm = _as_mpi4py(comm)
        self.path = Path(path)
        self.lock = self.path / LOCK_NAME
        self.previous = self.path / PREVIOUS_NAME
        self.moved: list[str] = []
        problem: str | None = None
        if self.comm.rank == 0:
            try:
                problem = self._claim(overwrite, resume)
            except OSError as exc:
                problem = f"cannot use output directory {self.path}: {exc}"
        problem, self.moved = self.comm.bcast((problem, self.moved), root=0)
        if problem:
            raise InputError(problem)
        self._released = False

    # ------------------------------------------------------------------------------------
    def _claim(self, overwrite: bool, resume: bool) -> str | None:
        if self.path.exists() and not self.path.is_dir():
            return f"output path {self.path} exists and is not a directory"
        self.path.mkdir(parents=True, exist_ok=True)
        problem = self._take_lock()
        if problem:
            return problem
        entries = sorted(p.name for p in self.path.iterdir() if p.name != LOCK_NAME)
        if resume or not entries:
            return None
        if not overwrite:
            self._drop_lock()
            what = "an earlier run" if (self.path / "run.h5").exists() else "files"
            return (f"output directory {self.path} holds {what} ({', '.join(entries[:4])}"
                    f"{', ...' if len(entries) > 4 else ''}); use --overwrite to replace it, "
                    f"-seepage_restart {self.path} to continue it, or -o another directory")
        # keep the earlier run until this one completes. If previous/ already holds a run
        # (an earlier --overwrite that did not complete), that one is the last complete run:
        # keep it, and discard the incomplete run on top.
        top = [n for n in entries if n != PREVIOUS_NAME]
        top_completed = _status(self.path) == "completed"
        if self.previous.exists() and not top_completed:
            for name in top:
                _remove(self.path / name)
            self.moved = ["(kept)"]
            return None
        if self.previous.exists():
            shutil.rmtree(self.previous)
        self.previous.mkdir()
        for name in top:
            os.replace(self.path / name, self.previous / name)
            self.moved.append(name)
        return None

    def _take_lock(self) -> str | None:
        info = {"pid": os.getpid(), "host": socket.gethostname(), "started": time.time(),
                "command": " ".join(sys.argv)}
        for _attempt in range(2):
            try:
                fd = os.open(self.lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
            except FileExistsError:
                try:
                    other = json.loads(self.lock.read_text())
                except (OSError, ValueError):
                    other = {}
                stale = other.get("host") == info["host"] and not _pid_alive(
                    int(other.get("pid", -1)))
                if stale:
                    log.warning("taking over the stale lock %s of process %s (no longer "
                                "running)", self.lock, other.get("pid"))
                    self.lock.unlink(missing_ok=True)
                    continue
                started = time.strftime("%Y-%m-%d %H:%M:%S",
                                        time.localtime(float(other.get("started", 0))))
                return (f"output directory {self.path} is in use by another run (pid "
                        f"{other.get('pid', '?')} on {other.get('host', '?')}, started "
                        f"{started}); wait for it, use another -o, or remove {self.lock} if "
                        f"that run is gone")
            with os.fdopen(fd, "w") as f:
                json.dump(info, f)
            return None
        return f"could not lock {self.lock}"

    def _drop_lock(self) -> None:
        self.lock.unlink(missing_ok=True)

    # ------------------------------------------------------------------------------------
    def release(self, *, completed: bool) -> None:
        """End the claim (collective): drop the lock; a completed run deletes ``previous/``."""
        if self._released:
            return
        self._released = True

        def finish() -> None:
            if completed and self.moved and self.previous.exists():
                shutil.rmtree(self.previous)
            self._drop_lock()

        _agree(self.comm, _run_checked(finish) if self.comm.rank == 0 else None, OSError)

    def kept_previous(self) -> str | None:
        """Where an earlier run was kept, if this run replaced one (for messages)."""
        return str(self.previous) if self.moved else None


def precheck(comm, path, *, overwrite: bool, restart: bool) -> None:
    """Refuse, before any set-up, a directory :class:`OutputDirectory` would refuse (collective).

    The same rules without claiming anything: a file in the way, an earlier run without
    ``overwrite``/``restart``, or a live lock.
    """
    comm = _as_mpi4py(comm)
    problem = None
    if path is not None and comm.rank == 0:
        p = Path(path)
        lock = p / LOCK_NAME
        if p.exists() and not p.is_dir():
            problem = f"output path {p} exists and is not a directory"
        elif lock.exists():
            try:
                other = json.loads(lock.read_text())
            except (OSError, ValueError):
                other = {}
            if other.get("host") != socket.gethostname() or _pid_alive(int(other.get("pid", -1))):
                problem = (f"output directory {p} is in use by another run (pid "
                           f"{other.get('pid', '?')} on {other.get('host', '?')}); wait for it, "
                           f"use another -o, or remove {lock} if that run is gone")
        elif p.is_dir() and not (overwrite or restart):
            entries = sorted(e.name for e in p.iterdir())
            if entries:
                what = "an earlier run" if (p / "run.h5").exists() else "files"
                problem = (f"output directory {p} holds {what} ({', '.join(entries[:4])}"
                           f"{', ...' if len(entries) > 4 else ''}); use --overwrite to replace "
                           f"it, -seepage_restart {p} to continue it, or -o another directory")
    problem = comm.bcast(problem, root=0)
    if problem:
        raise InputError(problem)
