"""Ctrl-C told apart from a ``KeyboardInterrupt`` that code raises: the command line's SIGINT
handler counts the signals it receives, so a user's controller that raises
``KeyboardInterrupt`` (or ``SystemExit``) is an error of that controller, while a real Ctrl-C
still stops the command (exit code 130)."""

from __future__ import annotations

import signal

_received = 0


def _handler(signum, frame):  # noqa: ARG001 - signal handler signature
    global _received
    _received += 1
    raise KeyboardInterrupt


def install() -> None:
    """Count SIGINTs from now on (in the main thread, when SIGINT has Python's own handler:
    an ignored SIGINT, as in a study's workers, stays ignored)."""
    global _received
    _received = 0
    try:
        if signal.getsignal(signal.SIGINT) is signal.default_int_handler:
            signal.signal(signal.SIGINT, _handler)
    except ValueError:  # not the main thread
        pass


def real(err: BaseException) -> bool:
    """True when ``err`` is a Ctrl-C the process received (not one raised by code). Where the
    handler is not :func:`install`'s (the Python API, a notebook) a ``KeyboardInterrupt`` is
    taken as a real Ctrl-C, since nothing tells them apart; where SIGINT is ignored (a
    study's workers) none can be."""
    if not isinstance(err, KeyboardInterrupt):
        return False
    try:
        handler = signal.getsignal(signal.SIGINT)
    except ValueError:  # pragma: no cover - not the main thread
        handler = None
    if handler is _handler:
        return _received > 0
    return handler is not signal.SIG_IGN


def stops(err: BaseException) -> bool:
    """True for what code may not raise to stop a run (``SystemExit``, ``KeyboardInterrupt``,
    ``GeneratorExit``), short of a real Ctrl-C."""
    return not isinstance(err, Exception) and not real(err)
