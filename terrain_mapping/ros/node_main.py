"""The Jazzy node skeleton shared by the three executables (``ros2 run terrain_mapping <exe>``).

Signals. rclpy's own handlers (installed by ``rclpy.init`` on the default context) shut the context down
from inside the signal handler, while a callback may still be running: the callback's next rclpy call
then fails with ``RCLError: context is not valid``. So the skeleton asks rclpy for no handlers and
installs :class:`StopSignals` instead: SIGINT, SIGTERM and SIGHUP only *note* a stop, the spin loop ends
at its next turn, and the node is destroyed before the context is shut down — every rclpy call happens
while the context is valid. The graph runner uses the same class.

Supervision. A node started by the graph runner (``terrain-mapping run --processes``) finds the
supervisor's pid in :data:`SUPERVISOR_PID_ENV` and asks Linux to kill it when its parent dies
(``prctl(PR_SET_PDEATHSIG)``), so no node outlives a supervisor killed with SIGKILL.
"""

from __future__ import annotations

import ctypes
import logging
import os
import signal
import sys
import threading
from collections.abc import Callable, Iterable
from contextlib import suppress
from types import FrameType, TracebackType
from typing import Any

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from terrain_mapping.domain.errors import TerrainMappingError

__all__ = ["STOP_SIGNALS", "SUPERVISOR_PID_ENV", "StopSignals", "die_with_supervisor", "quietly", "spin_node"]

log = logging.getLogger(__name__)

#: The signals that ask a node or a run to stop: Ctrl-C, ``kill``, a closed terminal.
STOP_SIGNALS: tuple[signal.Signals, ...] = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)

#: Set by the graph runner in a node process's environment: the pid of the supervising process.
SUPERVISOR_PID_ENV = "TERRAIN_MAPPING_SUPERVISOR_PID"

_PR_SET_PDEATHSIG = 1  # <linux/prctl.h>


class StopSignals:
    """While active (a ``with`` block), SIGINT/SIGTERM/SIGHUP are noted in :attr:`received`, not raised.

    Parameters
    ----------
    raise_until_armed : bool
        Until :meth:`arm` is called, a signal raises ``KeyboardInterrupt`` as usual (e.g. to abandon a
        slow start-up where nothing needs closing); after it, signals are only noted.

    A signal that is ignored when the block starts (``nohup``, a background job) stays ignored. Outside
    the main thread (where Python cannot install handlers) the block does nothing.
    """

    def __init__(
        self, signals: Iterable[signal.Signals] = STOP_SIGNALS, *, raise_until_armed: bool = False
    ) -> None:
        self.signals = tuple(signals)
        self.received: list[int] = []
        self._armed = not raise_until_armed
        self._previous: dict[int, Any] = {}

    @property
    def requested(self) -> bool:
        """Whether a stop signal has arrived."""
        return bool(self.received)

    @property
    def first(self) -> int | None:
        """The first signal received, or None."""
        return self.received[0] if self.received else None

    def arm(self) -> None:
        """From now on only note signals (e.g. once the node spins and must be torn down in order)."""
        self._armed = True

    def _note(self, signum: int, frame: FrameType | None) -> None:
        del frame
        self.received.append(signum)
        if not self._armed:
            raise KeyboardInterrupt

    def __enter__(self) -> StopSignals:
        if threading.current_thread() is threading.main_thread():
            for sig in self.signals:
                # An ignored signal stays ignored (nohup, a background job): the user chose that.
                if signal.getsignal(sig) is not signal.SIG_IGN:
                    self._previous[sig] = signal.signal(sig, self._note)
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)
        self._previous.clear()


def die_with_supervisor() -> bool:
    """Make this process die (SIGKILL) with its supervisor, if one is named in the environment.

    Returns False when the supervisor is already gone (this process was re-parented before it could ask),
    True otherwise. Linux only; elsewhere (or without a supervisor) it does nothing and returns True.

    Why here and not in a ``preexec_fn`` of the supervisor's ``Popen``: the supervisor has DDS threads
    running, and Python code between ``fork`` and ``exec`` in a threaded process can deadlock.
    """
    pid = os.environ.get(SUPERVISOR_PID_ENV, "")
    if not pid.isdigit() or not sys.platform.startswith("linux"):
        return True
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        if libc.prctl(_PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0) != 0:
            log.warning("prctl(PR_SET_PDEATHSIG) failed: %s", os.strerror(ctypes.get_errno()))
    except (OSError, AttributeError) as exc:
        log.warning("cannot ask to die with the supervisor: %s", exc)
    # Checked after the request: had the supervisor died before it, the signal would never come.
    return os.getppid() == int(pid)


def quietly(what: str, action: Callable[[], object]) -> None:
    """Run one teardown step; a failure (the context already gone) is logged, the teardown goes on."""
    try:
        action()
    except Exception as exc:  # RCLError, InvalidHandle: nothing left to tear down there
        log.debug("%s during shutdown: %s", what, exc)


def spin_node(factory: Callable[[], Node], args: list[str] | None = None) -> int:
    """``rclpy.init`` → build the node → spin until a stop signal → clean shutdown; returns the exit code.

    A :class:`TerrainMappingError` raised while building or spinning the node (an invalid parameter, a
    missing DEM) is reported in one line and gives exit code 2, instead of a traceback. SIGINT, SIGTERM
    and SIGHUP end the node cleanly with exit code 0 (a node's run has no end of its own: a stop is how
    it ends); a signal during start-up abandons the start-up, also with 0. A node whose supervisor is
    already gone exits with 1 at once.
    """
    logging.basicConfig(level=logging.INFO, format="[%(levelname)s] [%(name)s]: %(message)s")
    if not die_with_supervisor():
        print("error: the supervising process is gone; not starting", file=sys.stderr)
        return 1
    node: Node | None = None
    executor: SingleThreadedExecutor | None = None
    with StopSignals(raise_until_armed=True) as stop:
        try:
            rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
            node = factory()
            executor = SingleThreadedExecutor()
            executor.add_node(node)
            stop.arm()
            while not stop.requested:
                executor.spin_once(timeout_sec=0.1)
        except TerrainMappingError as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
        except (KeyboardInterrupt, ExternalShutdownException):
            pass
        finally:
            stop.arm()  # a second signal must not cut the teardown short
            if node is not None:
                close = getattr(node, "close", None)
                if callable(close):
                    quietly("closing the node", close)
            if executor is not None:
                quietly("shutting the executor down", executor.shutdown)
            if node is not None:
                quietly("destroying the node", node.destroy_node)
            with suppress(Exception):
                rclpy.try_shutdown()
    return 0
