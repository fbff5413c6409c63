"""The frame-source role: open() / read() / close(), usable as a context manager.

A source yields `Frame`s with timestamps in seconds from its start; `read()` returns None at
the end of the stream.  Opening a source that cannot work (missing file, no camera) raises a
`SourceError` subclass with a one-line message meant for the user.
"""
from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Iterator

from capture.types import Frame, Intrinsics


class SourceError(RuntimeError):
    """A source cannot be opened or read; the message is fit for the user."""


class SourceStalledError(SourceError):
    """A live camera stopped sending frames mid-run (unplugged, hung, network gone): the run
    ends there, with what it has."""


class SourceNotOpenError(SourceError):
    """read() or a property that needs the stream was used before open() or after close()."""


class FrameSource(ABC):
    """Base of the video-file, OAK-camera and session-replay sources."""

    #: short name used in recordings and status lines
    kind: str = "source"

    def __init__(self) -> None:
        self._open = False

    # -- the contract -------------------------------------------------------------------------
    def open(self) -> FrameSource:
        if not self._open:
            self._open_impl()
            self._open = True
        return self

    def read(self) -> Frame | None:
        """The next frame, or None at the end of the stream."""
        if not self._open:
            raise SourceNotOpenError(f"{self.kind} source is not open; call open() first")
        return self._read_impl()

    def close(self) -> None:
        if self._open:
            self._open = False
            self._close_impl()

    @property
    def is_open(self) -> bool:
        return self._open

    @property
    def fps(self) -> float:
        """Nominal frame rate (frames per second)."""
        self._require_open()
        return self._fps_impl()

    @property
    def intrinsics(self) -> Intrinsics | None:
        """Calibrated intrinsics of the frames, or None when the source does not know them."""
        self._require_open()
        return self._intrinsics_impl()

    def info(self) -> dict:
        """JSON-able description for a recording header."""
        return {"kind": self.kind}

    # -- helpers ------------------------------------------------------------------------------
    def _require_open(self) -> None:
        if not self._open:
            raise SourceNotOpenError(f"{self.kind} source is not open; call open() first")

    def __enter__(self) -> FrameSource:
        return self.open()

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __iter__(self) -> Iterator[Frame]:
        self._require_open()
        while (frame := self.read()) is not None:
            yield frame

    # -- backends implement -------------------------------------------------------------------
    @abstractmethod
    def _open_impl(self) -> None: ...

    @abstractmethod
    def _read_impl(self) -> Frame | None: ...

    @abstractmethod
    def _close_impl(self) -> None: ...

    @abstractmethod
    def _fps_impl(self) -> float: ...

    def _intrinsics_impl(self) -> Intrinsics | None:
        return None
