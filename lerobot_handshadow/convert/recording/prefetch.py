"""Run an iterator in a background thread so decoding overlaps with detection (numpy, cv2, rosbags
and MediaPipe release the GIL in their C code)."""

from __future__ import annotations

import queue
import threading
from collections.abc import Generator, Iterable

_END = object()


def prefetch[T](items: Iterable[T], depth: int = 8) -> Generator[T]:
    """Yield ``items`` in order, produced up to ``depth`` ahead by a worker thread.

    Exceptions raised by the producer are re-raised in the consumer. Closing the generator early
    stops the producer.
    """
    buffer: queue.Queue = queue.Queue(maxsize=depth)
    stop = threading.Event()

    def produce() -> None:
        try:
            for item in items:
                while not stop.is_set():
                    try:
                        buffer.put(item, timeout=0.1)
                        break
                    except queue.Full:
                        continue
                if stop.is_set():
                    return
            buffer.put(_END)
        except BaseException as err:  # handed to the consumer
            buffer.put(err)

    worker = threading.Thread(target=produce, name="handshadow-prefetch", daemon=True)
    worker.start()
    try:
        while True:
            item = buffer.get()
            if item is _END:
                return
            if isinstance(item, BaseException):
                raise item
            yield item
    finally:
        stop.set()
        worker.join(timeout=5.0)
