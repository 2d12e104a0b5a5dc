"""Where a Ctrl-C may end a long run: safe points the interruptible code marks itself.

A KeyboardInterrupt raised at an arbitrary bytecode (inside rclpy converting a message,
inside the executor building a callback's coroutine, inside the recorder writing) would
corrupt that call ("Unable to convert call argument", "coroutine was never awaited"). So
the command's signal handler (``diesel_ros.cli._run.SafeInterrupt``) only *asks* for a
stop (:func:`request_stop`), and the code that may be interrupted says where that is
safe by calling :func:`safe_point`: between two turns of the executor, where unwinding
closes the bags in order. ``LocalSession.spin_until`` does, every few milliseconds.

Whether a stop is pending is explicit state here, decided by the code that runs, never
by where a function happens to be defined. Signal handlers run in the main thread, as
does everything that calls :func:`safe_point`.
"""

from __future__ import annotations

__all__ = ["cancel_stop", "request_stop", "safe_point", "stop_pending", "take_stop"]

_pending = False


def request_stop() -> None:
    """Ask the running command to stop at its next safe point (called by a signal handler)."""
    global _pending
    _pending = True


def stop_pending() -> bool:
    """Whether a stop was asked for and has not been acted on yet."""
    return _pending


def take_stop() -> bool:
    """Act on a pending stop: True once per request (then it is no longer pending)."""
    global _pending
    pending, _pending = _pending, False
    return pending


def cancel_stop() -> None:
    """Forget a pending stop (the guard that asked for it is gone)."""
    global _pending
    _pending = False


def safe_point() -> None:
    """Raise KeyboardInterrupt here if a stop is pending; else return at once.

    Call it where stopping leaves nothing half done: outside node callbacks, between
    executor turns, with every resource in a ``with`` or ``try/finally`` that closes it.
    """
    if take_stop():
        raise KeyboardInterrupt
