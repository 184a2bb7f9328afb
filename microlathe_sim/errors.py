"""Errors a user can cause; the command line prints them as one line and exits with code 2."""


class MicrolatheError(Exception):
    """A user error: bad input, option or file. The message is one line naming what was wrong.

    ``exit_code`` is the command's exit code when it ends with this error, ``label`` what the
    command line prints before the message (a subclass may differ: a study stopped by Ctrl-C
    exits with 130, unlabelled)."""

    exit_code = 2
    label = "error: "


class ModelError(MicrolatheError):
    """The model file is missing, does not parse, or lacks a named element the simulator needs."""


def decode_text(data: bytes, where: str, error: type[MicrolatheError] = MicrolatheError) -> str:
    """``data`` as UTF-8 text, or one error naming ``where`` and the byte offset that is not
    UTF-8 (part programs, specs and results are ASCII/UTF-8 text)."""
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as err:
        line = data.count(b"\n", 0, err.start) + 1
        col = err.start - (data.rfind(b"\n", 0, err.start) + 1) + 1
        raise error(f"{where}:{line}:{col}: not UTF-8 text (byte {data[err.start]:#04x} at offset "
                    f"{err.start}); save the file as UTF-8 or ASCII") from None
