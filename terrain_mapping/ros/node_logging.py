"""Python ``logging`` records of a node process, sent to the node's rclpy logger (console and /rosout).

The cores log through ``logging.getLogger(__name__)`` (they are ROS-free); a node logs through
``node.get_logger()``. In a node process :func:`python_logging_to_rclpy` joins the two: a handler on the
root logger forwards every record to the rclpy child logger ``<node>.<python logger>`` (e.g.
``terrain_mapper.terrain_mapping.core.mapper``) at the matching severity. So rclpy decides what is
emitted — ``--ros-args --log-level debug`` or ``--log-level terrain_mapper:=debug`` (children inherit
their parent's level) — and records reach /rosout once the node exists, beside the node's own messages.

Python's own levels stay out of the way: this project's loggers pass everything (DEBUG) to the handler,
which asks rclpy first whether the severity is enabled, before formatting anything. Other libraries'
loggers keep Python's default (WARNING and above reach the handler), so a chatty dependency's debug
records are never even made. Python warnings are captured the same way (logger ``py.warnings``).
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Iterator
from contextlib import contextmanager

from rclpy.impl.rcutils_logger import RcutilsLogger
from rclpy.logging import LoggingSeverity, get_logger
from rclpy.node import Node

__all__ = ["OWN_LOGGERS", "RclpyLogHandler", "python_logging_to_rclpy", "severity_of"]

#: The Python loggers of this project, whose records all go to the handler (rclpy filters them).
OWN_LOGGERS = ("terrain_mapping", "radar_sim", "scan_controller")

# One call site per severity: rclpy keys a logging call's filters by its caller's frame and refuses a
# call site whose severity changes between calls ("Logger severity cannot be changed between calls").
_EMIT: dict[LoggingSeverity, Callable[[RcutilsLogger, str], object]] = {
    LoggingSeverity.DEBUG: lambda logger, text: logger.debug(text),
    LoggingSeverity.INFO: lambda logger, text: logger.info(text),
    LoggingSeverity.WARN: lambda logger, text: logger.warning(text),
    LoggingSeverity.ERROR: lambda logger, text: logger.error(text),
    LoggingSeverity.FATAL: lambda logger, text: logger.fatal(text),
}


def severity_of(levelno: int) -> LoggingSeverity:
    """The rclpy severity of a Python level (a level between two is rounded down, as Python compares)."""
    if levelno >= logging.CRITICAL:
        return LoggingSeverity.FATAL
    if levelno >= logging.ERROR:
        return LoggingSeverity.ERROR
    if levelno >= logging.WARNING:
        return LoggingSeverity.WARN
    if levelno >= logging.INFO:
        return LoggingSeverity.INFO
    return LoggingSeverity.DEBUG


class RclpyLogHandler(logging.Handler):
    """Forwards Python records to the rclpy logger ``name`` (one child logger per Python logger).

    Parameters
    ----------
    name : str
        The node's name: records go to the rclpy logger of that name until :meth:`bind` gives the node.
    """

    def __init__(self, name: str) -> None:
        super().__init__(level=logging.DEBUG)
        self.setFormatter(logging.Formatter("%(message)s"))  # rclpy adds severity, time and name
        self._base: RcutilsLogger = get_logger(name)
        self._children: dict[str, RcutilsLogger] = {}

    def bind(self, node: Node) -> None:
        """Log through ``node``'s logger from now on, so records also reach its /rosout publisher.

        Child loggers made before the node existed were not registered with /rosout: they are made anew.
        """
        self._base = node.get_logger()
        self._children.clear()

    def release(self) -> None:
        """Drop the child loggers (each unregisters from /rosout); call before the node is destroyed."""
        self._children.clear()

    def _logger_for(self, name: str) -> RcutilsLogger:
        child = self._children.get(name)
        if child is None:
            child = self._children[name] = self._base.get_child(name)
        return child

    def emit(self, record: logging.LogRecord) -> None:
        try:
            logger = self._logger_for(record.name)
            severity = severity_of(record.levelno)
            if logger.is_enabled_for(severity):
                _EMIT[severity](logger, self.format(record))
        except Exception:  # logging must never raise into the code that logged
            self.handleError(record)


@contextmanager
def python_logging_to_rclpy(name: str) -> Iterator[RclpyLogHandler]:
    """While active, Python logging goes to rclpy's logger ``name`` (see the module docstring).

    Yields the handler: call its :meth:`~RclpyLogHandler.bind` once the node exists. On exit the root
    logger, this project's loggers' levels and the capture of warnings are as they were.
    """
    handler = RclpyLogHandler(name)
    root = logging.getLogger()
    levels = {n: logging.getLogger(n).level for n in OWN_LOGGERS}
    root.addHandler(handler)
    for n in OWN_LOGGERS:
        logging.getLogger(n).setLevel(logging.DEBUG)
    logging.captureWarnings(True)
    try:
        yield handler
    finally:
        logging.captureWarnings(False)
        root.removeHandler(handler)
        for n, level in levels.items():
            logging.getLogger(n).setLevel(level)
        handler.release()
