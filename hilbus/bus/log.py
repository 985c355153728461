"""Bus logging with python-can's writers, chosen by file extension.

``.log`` is candump -L format (readable by canplayer, ``cantools decode``/``plot``), ``.asc`` Vector ASCII,
``.blf`` Vector binary, ``.mf4`` ASAM MDF 4 (python-can's writer, where asammdf is installed: the ``mf4``
extra; the DBC attached; about 0.3 ms per frame, so a lockstep run logging MF4 runs slower). A node closes
its log when its run ends; the command lines turn SIGINT, SIGTERM
and SIGHUP into a stop at a step boundary (``hilbus.cli.common.stop_on_signals``), so a log is complete
after any of them.
"""

from __future__ import annotations

import contextlib
import threading
from pathlib import Path

import can

LOG_SUFFIXES = (".log", ".asc", ".blf", ".mf4")


class LogError(Exception):
    """The log file cannot be written (message is one line)."""


def _mf4_writer(path: Path, start_s: float | None, dbc: Path | None) -> can.Listener:
    """python-can's MF4 writer, its time base moved to ``start_s``: the writer measures every frame from the
    wall clock at opening and clamps earlier stamps to it, which would put a lockstep log's frames (stamped
    from a fixed epoch in the past) all at one instant."""
    from datetime import UTC, datetime

    try:
        writer = can.io.MF4Writer(str(path), database=str(dbc) if dbc is not None else None)
    except NotImplementedError:
        raise LogError(
            f"cannot log to {path}: MF4 needs asammdf (pip install 'amt-hil[mf4]'); or use .log, .asc or .blf"
        ) from None
    if start_s is not None:
        writer._start_time = writer.last_timestamp = start_s
        writer._mdf.header.start_time = datetime.fromtimestamp(start_s, UTC)
    return writer


class WriteGuard:
    """What a file a run streams into does when a write is refused (disk full, a log on /dev/full): it keeps
    one line saying so in ``error``, stops writing, and sets ``stop_on_error`` (the runtime's stop event, set
    by ``hilbus.cli.noderun.run_node``), so the run ends at a step boundary with its summary and the command
    exits non-zero with that line, never a traceback."""

    error: str | None = None
    stop_on_error: threading.Event | None = None

    def failed(self, what: str, exc: OSError) -> None:
        """Record the first refused write of ``what`` and ask the run to stop."""
        if self.error is None:
            self.error = f"cannot write {what}: {exc.strerror or exc}; it ends at the last write that went out"
        if self.stop_on_error is not None:
            self.stop_on_error.set()


class BusLog(WriteGuard):
    """Write frames to ``path``; the format follows the extension (.log candump -L, .asc, .blf).

    ``channel`` names the bus in a .log file (candump needs an interface name, e.g. ``vcan0``); in .asc
    and .blf every frame goes on channel 1.
    """

    def __init__(
        self, path: Path | str, channel: str = "vcan0", start_s: float | None = None, dbc: Path | None = None
    ) -> None:
        """``start_s``: the time base of an MF4 log (its header's start time; lockstep passes its epoch), else
        the wall clock at opening; ``dbc``: attached to an MF4 log, so that MDF tools decode the frames."""
        self.path = Path(path)
        suffix = self.path.suffix.lower()
        if suffix not in LOG_SUFFIXES:
            raise LogError(
                f"cannot log to {self.path}: unknown extension {suffix or '(none)'!r}; use .log "
                f"(candump -L), .asc, .blf or .mf4"
            )
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            if suffix == ".mf4":
                self._writer = _mf4_writer(self.path, start_s, dbc)
            else:
                self._writer = can.Logger(str(self.path), **({"channel": channel} if suffix == ".log" else {}))
        except OSError as exc:
            raise LogError(
                f"cannot write log file {self.path}: {exc.strerror or exc}; check the folder exists and is writable"
            ) from None
        self.frames = 0
        self.closed = False

    def log(self, msg: can.Message, rx: bool | None = None) -> None:
        """Append one frame with its own timestamp; ``rx`` True/False marks it received/sent (default: the
        frame's ``is_rx``; python-can's virtual bus delivers the sender's flag); the channel is the log's."""
        if self.closed:  # after a refused write: the run is stopping, the frames are counted nowhere
            return
        channel, is_rx = msg.channel, msg.is_rx
        msg.channel = None
        if rx is not None:
            msg.is_rx = rx
        try:
            self._writer.on_message_received(msg)
        except OSError as exc:
            self._refused(exc)
            return
        finally:
            msg.channel, msg.is_rx = channel, is_rx
        self.frames += 1

    def _refused(self, exc: OSError) -> None:
        """A write failed: remember it, ask the run to stop, and close the file (what reached it stays)."""
        self.failed(f"bus log {self.path}", exc)
        self.close()

    def flush(self) -> None:
        """Push buffered text to the OS (BLF keeps its current container until close)."""
        file = getattr(self._writer, "file", None)
        if file is not None and not file.closed:
            try:
                file.flush()
            except OSError as exc:
                self._refused(exc)

    def close(self) -> None:
        """Flush and close; safe to call twice. A refused final flush is recorded in ``error``."""
        if not self.closed:
            self.closed = True
            try:
                self._writer.stop()
            except OSError as exc:
                self.failed(f"bus log {self.path}", exc)
                file = getattr(self._writer, "file", None)
                if file is not None:  # the buffer could not go out: drop it, release the descriptor
                    with contextlib.suppress(OSError):
                        file.close()

    def __enter__(self) -> BusLog:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
