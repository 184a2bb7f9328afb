"""The ``microlathe`` command (also ``python -m microlathe_sim``).

Deliberately light: MuJoCo, numpy and scipy are imported inside ``main``, so that Ctrl-C at any
moment, even while they are still loading, ends with one line and exit code 130.
"""

import sys


def main(argv=None) -> int:
    try:
        from microlathe_sim.cli import main as cli_main

        code = cli_main(argv)
    except KeyboardInterrupt:  # start-up, or a second Ctrl-C while stopping in order
        words = [a for a in (sys.argv[1:] if argv is None else argv) if not a.startswith("-")]
        print(" ".join(["microlathe", *words[:1]]) + ": interrupted", file=sys.stderr)
        code = 130
    if code == 130:
        _quiet_from_now_on()
    return code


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
