"""Errors a user can cause; the command line prints them as one line and exits with code 2."""


class MicrolatheError(Exception):
    """A user error: bad input, option or file. The message is one line naming what was wrong."""


class ModelError(MicrolatheError):
    """The model file is missing, does not parse, or lacks a named element the simulator needs."""
