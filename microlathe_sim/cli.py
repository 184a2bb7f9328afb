"""The ``microlathe`` command: the parser, built from the commands' records, and ``main``.
Where output goes (terminal, JSON) and the exit code are decided only here.

Light at import: the parser is built from pure data (:data:`microlathe_sim.commands.COMMANDS`,
the controllers' registry, the settings registry), so that ``--help`` and an argument error
answer at once; each command imports what it runs inside its function, and :func:`preload`
imports the same modules up front (``__main__`` calls it with Ctrl-C held back).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from microlathe_sim import interrupts
from microlathe_sim.commands import COMMANDS, Outcome
from microlathe_sim.commands.base import print_table
from microlathe_sim.errors import MicrolatheError


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors (exit code 2, no usage dump)."""

    def error(self, message: str):  # noqa: D401 - argparse API
        self.exit(2, f"{self.prog}: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="microlathe",
                     description="Simulated PZT step-feed micro-lathe (Castillo-Castaneda and "
                                 "Okazaki, Meccanica 2009).")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True
    for command in COMMANDS.values():
        p = sub.add_parser(command.name, help=command.help, description=command.description,
                           epilog=command.epilog() if command.epilog else None)
        command.arguments(p)
    return parser


def check_outputs(args) -> None:
    """Every output of the command checked before it runs: nothing computed is lost."""
    COMMANDS[args.command].check_outputs(args)


def preload(argv: Sequence[str]) -> None:
    """Import what the command will import anyway, at start-up (``__main__`` holds Ctrl-C back
    meanwhile): MuJoCo, numpy, scipy and the simulator for the commands that simulate, figures
    for those that draw, the study engine, rerun for --rrd and view. Nothing is imported that
    the command would not use; ``--help`` and an argument error import nothing (``main``
    prints them)."""
    import contextlib
    import importlib
    import io

    try:
        with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
            args = build_parser().parse_args(list(argv))
    except SystemExit:
        return
    for name in COMMANDS[args.command].modules(args):
        try:
            importlib.import_module(name)
        except ImportError:  # the command says so itself, in its own words
            pass


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``microlathe`` with ``argv`` (default the process's); returns the exit code."""
    args = build_parser().parse_args(argv)
    interrupts.install()  # a KeyboardInterrupt raised by user code is not a Ctrl-C
    command = COMMANDS[args.command]
    outcome = Outcome(args.command)
    try:
        check_outputs(args)
        result = command.run(args, outcome)
    except MicrolatheError as err:  # one line
        print(f"microlathe {args.command}: {err.label}{err}", file=sys.stderr)
        return err.exit_code
    except KeyboardInterrupt:
        print(f"microlathe {args.command}: interrupted", file=sys.stderr)
        return 130
    if getattr(args, "json", False):
        from microlathe_sim.servo import dumps

        print(dumps(result, indent=2))
    elif command.prints == "table":
        print_table(result)
    if outcome.exit_code:
        return outcome.exit_code
    if outcome.notes:
        print(f"microlathe {args.command}: error: {'; '.join(outcome.notes)}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
