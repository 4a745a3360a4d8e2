"""Helpers of the fault tests: run the command line (serial or under mpiexec) with a timeout.

A hang fails the test (``subprocess.TimeoutExpired``) instead of stalling CI.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

from mpiutil import MPI_ENV

ROOT = Path(__file__).resolve().parents[1]
CASES = ROOT / "cases"


def env() -> dict:
    e = {k: v for k, v in os.environ.items() if not k.startswith(("OMPI_", "PMIX_", "OPAL_"))}
    e.update(MPI_ENV)
    e["PYTHONPATH"] = str(ROOT) + os.pathsep + e.get("PYTHONPATH", "")
    return e


def command(args: list[str], n: int | None = None) -> list[str]:
    """``python -m sphpetsc ARGS`` (n None) or under ``mpiexec -n n python -m mpi4py``."""
    if n is None:
        return [sys.executable, "-m", "sphpetsc", *map(str, args)]
    return [shutil.which("mpiexec") or "mpiexec", "-n", str(n), sys.executable, "-m", "mpi4py",
            "-m", "sphpetsc", *map(str, args)]


def cli(args: list[str], *, n: int | None = None, timeout: float = 120.0, cwd=None
        ) -> subprocess.CompletedProcess:
    """Run the command line to its end (any exit code)."""
    return subprocess.run(command(args, n), capture_output=True, text=True, timeout=timeout,
                          cwd=cwd or ROOT, env=env())


def interrupt_after(args: list[str], *, when, n: int | None = None, sig=signal.SIGINT,
                    timeout: float = 120.0, cwd=None) -> tuple[int, str, str]:
    """Start the command line, send ``sig`` once ``when(line)`` is true for a stdout line.

    Returns (exit code, stdout, stderr). With ``sig = SIGKILL`` the run gets no chance to
    write anything more.
    """
    proc = subprocess.Popen(command(args, n), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, cwd=cwd or ROOT, env=env(), start_new_session=True)
    lines = []
    t0 = time.time()
    sent = False
    try:
        for line in proc.stdout:
            lines.append(line)
            if not sent and when(line):
                if sig == signal.SIGKILL:
                    os.killpg(proc.pid, signal.SIGKILL)
                else:
                    proc.send_signal(sig)
                sent = True
            if time.time() - t0 > timeout:
                raise subprocess.TimeoutExpired(proc.args, timeout)
        out, err = proc.communicate(timeout=timeout)
    except BaseException:
        os.killpg(proc.pid, signal.SIGKILL)
        raise
    assert sent, "the run ended before the interrupt: " + "".join(lines)[-2000:]
    return proc.returncode, "".join(lines) + (out or ""), err
