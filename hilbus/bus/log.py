"""Bus logging with python-can's writers, chosen by file extension.

``.log`` is candump -L format (readable by canplayer, ``cantools decode``/``plot``), ``.asc`` Vector ASCII,
``.blf`` Vector binary. A node closes its log when its run ends; the command lines turn SIGINT, SIGTERM
and SIGHUP into a stop at a step boundary (``hilbus.cli.common.stop_on_signals``), so a log is complete
after any of them.
"""

from __future__ import annotations

from pathlib import Path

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
            raise LogError(
                f"cannot log to {self.path}: unknown extension {suffix or '(none)'!r}; use .log "
                f"(candump -L), .asc or .blf"
            )
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            kwargs = {"channel": channel} if suffix == ".log" else {}
            self._writer = can.Logger(str(self.path), **kwargs)
        except OSError as exc:
            raise LogError(
                f"cannot write log file {self.path}: {exc.strerror or exc}; check the folder exists and is writable"
            ) from None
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
