"""The ``microlathe`` command (also ``python -m microlathe_sim``).

Deliberately light: MuJoCo, numpy and scipy are imported inside ``main`` with SIGINT blocked, so
that Ctrl-C at any moment of the start-up ends with one line and exit code 130. (An interrupt
that lands inside a compiled extension's import can break that import in odd ways, e.g. numpy's
"could not import module datetime", or leave CPython's "unhandled KeyboardInterrupt" flag set by
an extension's own ``PyRun_String``, which kills the process with SIGINT at exit.)
"""

import sys


def main(argv=None) -> int:
    import _signal  # built in and already loaded: no import to interrupt before the block

    args = sys.argv[1:] if argv is None else list(argv)
    blocked = _signal.pthread_sigmask(_signal.SIG_BLOCK, {_signal.SIGINT})
    try:
        from microlathe_sim.cli import main as cli_main
        from microlathe_sim.cli import preload

        preload(args)  # the command's own heavy modules, while Ctrl-C waits
    except BaseException:
        _signal.pthread_sigmask(_signal.SIG_SETMASK, blocked)
        raise
    if _signal.SIGINT in _signal.sigpending():
        _signal.signal(_signal.SIGINT, _signal.SIG_IGN)  # discards the pending interrupt
        _signal.pthread_sigmask(_signal.SIG_SETMASK, blocked)
        return _interrupted(args)
    _signal.pthread_sigmask(_signal.SIG_SETMASK, blocked)
    try:
        code = cli_main(args)
    except KeyboardInterrupt:  # a second Ctrl-C while stopping in order
        code = _interrupted(args)
    if code == 130:
        _quiet_from_now_on()
    return code


def _interrupted(args) -> int:
    words = [a for a in args if not a.startswith("-")]
    print(" ".join(["microlathe", *words[:1]]) + ": interrupted", file=sys.stderr)
    _quiet_from_now_on()
    return 130


def _quiet_from_now_on() -> None:
    """After an interrupt has been reported: a further Ctrl-C (or one still pending while the
    interpreter shuts down) ends nothing else and prints nothing."""
    import signal

    try:
        signal.signal(signal.SIGINT, signal.SIG_IGN)
    except ValueError:  # not the main thread: nothing to quiet
        pass


if __name__ == "__main__":
    sys.exit(main())
