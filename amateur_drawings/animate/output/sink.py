"""One output file fed a frame at a time while the next is rendered: :class:`FrameSink`."""

from __future__ import annotations

import contextlib
import os
import queue
import threading
from pathlib import Path

import numpy as np

from amateur_drawings.animate.errors import AnimationError
from amateur_drawings.util.fileio import atomic_path


class FrameSink:
    """One output file that takes frames one at a time while they are rendered: a thread encodes each frame (this
    process's C LZW for a GIF, :mod:`amateur_drawings.animate.output.gif`; or piped to an ffmpeg process) while the
    rendering thread draws the next (the file appears, atomically, when :meth:`close` returns; any error, raised by
    :meth:`write` or :meth:`close`, leaves no file). Use as a context manager, or call :meth:`close` (:meth:`abort`
    on failure).

    ``start(tmp)`` is called here, in the calling thread (it may start an ffmpeg process: processes are started
    from one thread), and returns ``consume(frames)``, which the feeding thread runs over the frames written: it
    writes ``tmp`` and raises :class:`AnimationError` naming ``path`` for a bad frame."""

    #: Frames waiting for the feeding thread at most (a few, so rendering runs ahead of a busy encoder briefly).
    QUEUE_FRAMES = 8

    def __init__(self, path: str | os.PathLike, suffix: str, start):
        self.path = Path(path)
        self._stack = contextlib.ExitStack()
        tmp = self._stack.enter_context(atomic_path(path, suffix=suffix))
        try:
            consume = start(tmp)
        except BaseException as error:
            self._stack.__exit__(type(error), error, error.__traceback__)
            raise
        self._queue: queue.Queue = queue.Queue(self.QUEUE_FRAMES)
        self._error: BaseException | None = None
        self._ended = False
        self._closed = False
        self._thread = threading.Thread(target=self._feed, args=(consume,), name=f"encode {self.path.name}",
                                        daemon=True)
        self._thread.start()

    def _frames(self):
        """The frames written, each one's ``done`` called once the consumer asks for the next (it has finished
        with it then: the GIF encoder has encoded it, ffmpeg's pipe has taken it)."""
        while (item := self._queue.get()) is not None:
            self._finished()
            frame, self._pending = item
            yield frame
        self._finished()
        self._ended = True

    def _finished(self) -> None:
        done, self._pending = self._pending, None
        if done is not None:
            done()

    def _feed(self, consume) -> None:
        self._pending = None
        try:
            consume(self._frames())
        except BaseException as error:  # handed to the rendering thread by write() / close()
            self._error = error
            self._finished()
            # Unblock a writer waiting on a full queue, and hand back every frame still queued.
            while not self._ended and (item := self._queue.get()) is not None:
                if item[1] is not None:
                    item[1]()

    def write(self, frame: np.ndarray, done=None) -> None:
        """Queue ``frame`` for encoding; ``done()`` (when given) is called, from the feeding thread, once the frame
        is no longer needed, so its buffer may be drawn over again."""
        if self._error is not None:
            if done is not None:
                done()
            raise self._error
        self._queue.put((frame, done))

    def close(self) -> Path:
        """Wait for the encoder to finish and move the file into place."""
        if self._closed:
            return self.path
        self._closed = True
        self._queue.put(None)
        self._thread.join()
        if self._error is not None:
            error = self._error
            self._stack.__exit__(type(error), error, error.__traceback__)
            raise error
        self._stack.close()
        return self.path

    def abort(self, error: BaseException | None = None) -> None:
        """Stop the encoder and remove the unfinished file."""
        if self._closed:
            return
        self._closed = True
        self._queue.put(None)
        self._thread.join()
        error = error or self._error or AnimationError(f"{self.path}: writing aborted")
        with contextlib.suppress(BaseException):
            self._stack.__exit__(type(error), error, error.__traceback__)

    def __enter__(self) -> "FrameSink":
        return self

    def __exit__(self, kind, error, traceback) -> None:
        if error is None:
            self.close()
        else:
            self.abort(error)

