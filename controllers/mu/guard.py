"""Run numerical library calls that can hang in a separate process with a time limit.

slycot's H∞ routines can loop without returning on a rank-deficient problem (measured: > 15 s for sb10ad,
> 30 s through python-control). A Fortran call cannot be interrupted from a Python thread, so every such call
goes to one persistent worker process (``python -m controllers.mu._worker``, started on first use; it shares no
state or threads with the caller). A call that overruns its limit kills the worker, a fresh one starts on the next
call, and :class:`GuardTimeout` reaches the caller. One call costs ~0.1 ms of pipe overhead.
"""
from __future__ import annotations

import atexit
import os
import pickle
import select
import struct
import subprocess
import sys
import threading
from pathlib import Path

from .errors import GuardTimeout, NumericalFailure

_ROOT = str(Path(__file__).resolve().parents[2])   # the directory holding the controllers package
_HEADER = struct.Struct("<Q")


def _read_exact(fd: int, n: int, deadline_s: float | None) -> bytes:
    import time

    buf = bytearray()
    end = None if deadline_s is None else time.monotonic() + deadline_s
    while len(buf) < n:
        if end is not None:
            left = end - time.monotonic()
            if left <= 0 or not select.select([fd], [], [], left)[0]:
                raise TimeoutError
        chunk = os.read(fd, n - len(buf))
        if not chunk:
            raise EOFError
        buf += chunk
    return bytes(buf)


def send_message(stream, obj) -> None:
    data = pickle.dumps(obj, protocol=pickle.HIGHEST_PROTOCOL)
    stream.write(_HEADER.pack(len(data)) + data)
    stream.flush()


def read_message(fd: int, timeout: float | None = None):
    (n,) = _HEADER.unpack(_read_exact(fd, _HEADER.size, timeout))
    return pickle.loads(_read_exact(fd, n, timeout))


class GuardedWorker:
    """One worker process serving :mod:`controllers.mu._worker_calls` functions by name."""

    def __init__(self) -> None:
        self._proc: subprocess.Popen | None = None
        self._lock = threading.Lock()
        self.restarts = 0

    def _start(self) -> None:
        env = dict(os.environ)
        env["PYTHONPATH"] = _ROOT + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
        env.setdefault("OMP_NUM_THREADS", "1")
        self._proc = subprocess.Popen([sys.executable, "-m", "controllers.mu._worker"], stdin=subprocess.PIPE,
                                      stdout=subprocess.PIPE, env=env, cwd=_ROOT)

    def _kill(self) -> None:
        if self._proc is not None:
            self._proc.kill()
            self._proc.wait(timeout=5)
            for s in (self._proc.stdin, self._proc.stdout):
                s.close()
        self._proc = None

    def call(self, name: str, *args, timeout: float = 10.0, **kwargs):
        """Run ``_worker_calls.<name>(*args, **kwargs)`` in the worker; raise :class:`GuardTimeout` after ``timeout`` s."""
        with self._lock:
            if self._proc is None or self._proc.poll() is not None:
                self._start()
                timeout += 10.0   # first call: allow for the worker's imports
            try:
                send_message(self._proc.stdin, (name, args, kwargs))
                status, payload = read_message(self._proc.stdout.fileno(), timeout)
            except TimeoutError:
                self._kill()
                self.restarts += 1
                raise GuardTimeout(f"{name} did not return within {timeout:g} s; the call was abandoned") from None
            except (EOFError, BrokenPipeError, OSError) as exc:
                self._kill()
                raise NumericalFailure(f"{name}: the worker process died ({type(exc).__name__})") from None
        if status == "err":
            kind, msg = payload
            raise NumericalFailure(f"{name}: {kind}: {msg}")
        return payload

    def close(self) -> None:
        with self._lock:
            self._kill()

    def cpu_seconds(self) -> float:
        """CPU time (user + system, s) the current worker process has used (0 if none; Linux /proc)."""
        if self._proc is None:
            return 0.0
        try:
            fields = Path(f"/proc/{self._proc.pid}/stat").read_text().rsplit(")", 1)[1].split()
            return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
        except (OSError, ValueError, IndexError):
            return 0.0


_WORKER = GuardedWorker()
atexit.register(_WORKER.close)


def worker_cpu_seconds() -> float:
    """CPU seconds used so far by the shared worker (for benchmarks)."""
    return _WORKER.cpu_seconds()


def guarded(name: str, *args, timeout: float = 10.0, **kwargs):
    """Call a worker function through the shared worker (see :class:`GuardedWorker`)."""
    return _WORKER.call(name, *args, timeout=timeout, **kwargs)
