"""The ``microlathe`` subcommands, one :class:`~microlathe_sim.commands.base.Command` record
each: its arguments, what it runs, how its result is printed, the outputs checked before it
runs and the modules to preload. ``cli`` builds the parser and runs them from :data:`COMMANDS`
alone.

Modules: ``base`` (the Command and Outcome records, the shared options and up-front checks),
``simulate`` (feed, hold, check, drive-curve, run), ``studies`` (reproduce, compare, study),
``fit`` (fit), ``cut`` (machine), ``view`` (view), ``log_check`` (log-check). Light at
import: each command imports what it runs inside its function, so that ``--help`` loads neither
MuJoCo nor scipy nor matplotlib nor rerun.
"""

from microlathe_sim.commands.base import Command, Outcome
from microlathe_sim.commands.cut import MACHINE
from microlathe_sim.commands.fit import FIT
from microlathe_sim.commands.log_check import LOG_CHECK
from microlathe_sim.commands.simulate import CHECK, DRIVE_CURVE, FEED, HOLD, RUN
from microlathe_sim.commands.studies import COMPARE, REPRODUCE, STUDY
from microlathe_sim.commands.view import VIEW, NoDisplay

COMMANDS: dict[str, Command] = {c.name: c for c in (FEED, HOLD, CHECK, DRIVE_CURVE, RUN,
                                                     REPRODUCE, COMPARE, STUDY, FIT, MACHINE,
                                                     VIEW, LOG_CHECK)}
"""Every subcommand, in ``microlathe --help``'s order."""

__all__ = ["COMMANDS", "Command", "NoDisplay", "Outcome"]
