"""Entry point of the guard's worker process: serve ``_worker_calls`` functions over stdin/stdout."""
from __future__ import annotations

import os
import sys

from controllers.mu import _worker_calls
from controllers.mu.guard import read_message, send_message


def main() -> None:
    fd_in = sys.stdin.buffer.fileno()
    out = os.fdopen(os.dup(sys.stdout.buffer.fileno()), "wb")
    sys.stdout = sys.stderr   # a library that prints must not corrupt the message stream
    while True:
        try:
            name, args, kwargs = read_message(fd_in)
        except EOFError:
            return
        try:
            send_message(out, ("ok", getattr(_worker_calls, name)(*args, **kwargs)))
        except Exception as exc:  # reported by type name and message: slycot's exceptions do not pickle
            send_message(out, ("err", (type(exc).__name__, str(exc))))


if __name__ == "__main__":
    main()
