"""Progress of a run: the JIT compile timer, the heartbeat of a long step and the log."""

from __future__ import annotations

import sys
import threading
import time
from collections.abc import Callable

__all__ = ["CompileTimer", "Heartbeat", "log_to", "quiet"]


class CompileTimer:
    """Seconds JAX spends tracing, lowering and compiling, from its monitoring events
    (`total`, summed over the process since :meth:`ensure` first ran)."""

    EVENTS = (
        "/jax/core/compile/jaxpr_trace_duration",
        "/jax/core/compile/jaxpr_to_mlir_module_duration",
        "/jax/core/compile/backend_compile_duration",
    )
    total = 0.0
    _registered = False
    _lock = threading.Lock()
    _total_lock = threading.Lock()

    @classmethod
    def ensure(cls):
        """Register the listener (once per process)."""
        with cls._lock:
            if cls._registered:
                return
            try:
                import jax.monitoring

                def listener(event, duration, **kwargs):
                    if event in cls.EVENTS:  # also from jflex's background compile thread
                        with cls._total_lock:
                            cls.total += float(duration)

                jax.monitoring.register_event_duration_secs_listener(listener)
            except Exception:  # older/newer JAX without these hooks: report no compile time
                pass
            cls._registered = True


class Heartbeat:
    """Context manager printing the elapsed time of a long step to `stream`: an updating
    line on a terminal, otherwise a line every `interval` seconds, ending with `hint`."""

    def __init__(
        self,
        label: str,
        stream=None,
        interval: float = 30.0,
        enabled: bool = True,
        hint: str = "",
    ):
        self.label = label
        self.hint = f" {hint}" if hint else ""
        self.stream = sys.stderr if stream is None else stream
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.interval = 1.0 if self.tty else interval
        self.enabled = enabled
        self._stop = threading.Event()
        self._thread = None
        self.t0 = 0.0

    def _loop(self):
        while not self._stop.wait(self.interval):
            el = time.perf_counter() - self.t0
            try:
                if self.tty:
                    self.stream.write(f"\r  {self.label}: {el:.0f} s elapsed{self.hint} ")
                else:
                    self.stream.write(
                        f"  {self.label}: still running, {el:.0f} s elapsed{self.hint}\n"
                    )
                self.stream.flush()
            except (ValueError, OSError):
                return

    def __enter__(self):
        self.t0 = time.perf_counter()
        if self.enabled:
            self._thread = threading.Thread(target=self._loop, daemon=True)
            self._thread.start()
        return self

    def __exit__(self, *exc):
        self._stop.set()
        if self._thread is not None:
            self._thread.join()
            if self.tty:
                try:
                    self.stream.write("\r\033[K")
                    self.stream.flush()
                except (ValueError, OSError):
                    pass
        return False


def quiet(msg: str) -> None:
    """A log that drops its messages."""


def log_to(stream) -> Callable[[str], None]:
    """A log writing each message as a line to `stream` (None: nowhere), flushed."""

    def log(msg: str):
        if stream is not None:
            stream.write(msg + "\n")
            stream.flush()

    return log
