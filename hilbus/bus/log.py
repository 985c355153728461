"""Bus logging with python-can's writers, chosen by file extension, closed on Ctrl-C and SIGTERM too.

``.log`` is candump -L format (readable by canplayer, ``cantools decode``/``plot``), ``.asc`` Vector ASCII,
``.blf`` Vector binary. :func:`termination_raises` turns SIGTERM/SIGHUP into ``SystemExit`` (SIGINT already
raises ``KeyboardInterrupt``) so ``with BusLog(...)`` / ``finally`` blocks run and nothing is lost.
"""

from __future__ import annotations

import signal
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from types import FrameType

import can

LOG_SUFFIXES = (".log", ".asc", ".blf")


class LogError(Exception):
    """The log file cannot be written (message is one line)."""


class BusLog:
    """Write frames to ``path``; the format follows the extension (.log candump -L, .asc, .blf).

    ``channel`` names the bus in a .log file (candump needs an interface name, e.g. ``vcan0``); in .asc
    and .blf every frame goes on channel 1.
    """

    def __init__(self, path: Path | str, channel: str = "vcan0") -> None:
        self.path = Path(path)
        suffix = self.path.suffix.lower()
        if suffix not in LOG_SUFFIXES:
            raise LogError(f"cannot log to {self.path}: unknown extension {suffix or '(none)'!r}; use .log "
                           f"(candump -L), .asc or .blf")
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            kwargs = {"channel": channel} if suffix == ".log" else {}
            self._writer = can.Logger(str(self.path), **kwargs)
        except OSError as exc:
            raise LogError(f"cannot write log file {self.path}: {exc.strerror or exc}; check the folder "
                           f"exists and is writable") from None
        self.frames = 0
        self.closed = False

    def log(self, msg: can.Message, rx: bool | None = None) -> None:
        """Append one frame with its own timestamp; ``rx`` True/False marks it received/sent (default: the
        frame's ``is_rx``; python-can's virtual bus delivers the sender's flag); the channel is the log's."""
        channel, is_rx = msg.channel, msg.is_rx
        msg.channel = None
        if rx is not None:
            msg.is_rx = rx
        try:
            self._writer.on_message_received(msg)
        finally:
            msg.channel, msg.is_rx = channel, is_rx
        self.frames += 1

    def flush(self) -> None:
        """Push buffered text to the OS (BLF keeps its current container until close)."""
        file = getattr(self._writer, "file", None)
        if file is not None and not file.closed:
            file.flush()

    def close(self) -> None:
        """Flush and close; safe to call twice."""
        if not self.closed:
            self.closed = True
            self._writer.stop()

    def __enter__(self) -> BusLog:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _raise_exit(signum: int, frame: FrameType | None) -> None:
    raise SystemExit(128 + signum)


def _raise_interrupt(signum: int, frame: FrameType | None) -> None:
    raise KeyboardInterrupt


def install_termination_handlers() -> dict[int, object]:
    """SIGINT -> KeyboardInterrupt, SIGTERM/SIGHUP -> SystemExit(128 + signum); returns the previous
    handlers (for :func:`restore_handlers`). Main thread only."""
    previous: dict[int, object] = {}
    wanted = {signal.SIGINT: _raise_interrupt, signal.SIGTERM: _raise_exit}
    if hasattr(signal, "SIGHUP"):
        wanted[signal.SIGHUP] = _raise_exit
    for signum, handler in wanted.items():
        previous[signum] = signal.signal(signum, handler)
    return previous


def restore_handlers(previous: dict[int, object]) -> None:
    for signum, handler in previous.items():
        signal.signal(signum, handler)


@contextmanager
def termination_raises() -> Iterator[None]:
    """Within the block, SIGINT/SIGTERM/SIGHUP raise (so ``finally`` and ``with`` exits run)."""
    previous = install_termination_handlers()
    try:
        yield
    finally:
        restore_handlers(previous)
