"""Files a user names, checked for what they are before they are read or written: a folder, a
FIFO, a device or a symbolic link where a regular file is meant is one error saying so, and the
outputs are opened without following a symbolic link (``O_NOFOLLOW``), or written beside their
name and renamed over it (:func:`replacing`: a link planted there is replaced, never written
through)."""

from __future__ import annotations

import contextlib
import os
import stat
import tempfile
from pathlib import Path

from microlathe_sim.errors import MicrolatheError

NAME_MAX = 255
"""The longest file name (one path component, in bytes) of Linux's file systems."""


def kind(path: Path | str) -> str:
    """What ``path`` is, without following a final symbolic link: ``missing``, ``file``,
    ``folder``, ``link``, ``fifo``, ``device``, ``socket`` or ``other``."""
    try:
        mode = os.lstat(path).st_mode
    except FileNotFoundError:
        return "missing"
    except OSError:  # a name too long, a parent that is a file: treated as absent here
        return "missing"
    if stat.S_ISREG(mode):
        return "file"
    if stat.S_ISDIR(mode):
        return "folder"
    if stat.S_ISLNK(mode):
        return "link"
    if stat.S_ISFIFO(mode):
        return "fifo"
    if stat.S_ISCHR(mode) or stat.S_ISBLK(mode):
        return "device"
    if stat.S_ISSOCK(mode):
        return "socket"
    return "other"


WHAT = {"folder": "is a folder, not a file", "link": "is a symbolic link",
        "fifo": "is not a regular file (a FIFO)", "device": "is not a regular file (a device)",
        "socket": "is not a regular file (a socket)", "other": "is not a regular file"}


def input_file(path: Path | str, what: str,
               error: type[MicrolatheError] = MicrolatheError) -> Path:
    """``path`` if it names a regular file (a symbolic link to one is followed), else one
    ``error``: ``WHAT PATH does not exist``, ``is a folder``, ``is not a regular file`` (a
    FIFO or a device would block or never end)."""
    p = Path(path)
    if str(path) == "":
        raise error(f"{what}: an empty file name")
    try:
        mode = os.stat(p).st_mode
    except (FileNotFoundError, NotADirectoryError):
        raise error(f"{what} {p} does not exist") from None
    except OSError as err:
        raise error(f"{what} {p}: {err.strerror or err}") from None
    if stat.S_ISDIR(mode):
        raise error(f"{what} {p} is a folder, not a file")
    if not stat.S_ISREG(mode):
        raise error(f"{what} {p} is not a regular file")
    return p


def output_file(path: Path | str, what: str) -> Path:
    """``path`` if a file may be written there: absent or a regular file, never a folder, a
    symbolic link, a FIFO or a device (what is written would go elsewhere, or block)."""
    p = Path(path)
    found = kind(p)
    if found not in ("missing", "file"):
        raise MicrolatheError(f"{what} {p} {WHAT[found]}; remove it or choose another place")
    return p


def name_checked(path: Path | str, what: str) -> Path:
    """``path`` unless it is empty or one of its names is longer than the file system
    allows (:data:`NAME_MAX` bytes)."""
    if str(path) == "":
        raise MicrolatheError(f"{what}: an empty name; give a file or folder name")
    for part in Path(path).parts:
        if len(os.fsencode(part)) > NAME_MAX:
            raise MicrolatheError(f"{what} {str(path)[:60]}...: a name of "
                                  f"{len(os.fsencode(part))} bytes, more than the "
                                  f"{NAME_MAX} a file system allows")
    return Path(path)


def open_new(path: Path | str, *, append: bool = False) -> int:
    """A file descriptor writing ``path`` (created, truncated unless ``append``) that never
    follows a symbolic link (``O_NOFOLLOW``: a planted link is an error, not a way out)."""
    flags = os.O_WRONLY | os.O_CREAT | os.O_NOFOLLOW | os.O_CLOEXEC | os.O_NONBLOCK
    flags |= os.O_APPEND if append else os.O_TRUNC
    try:
        fd = os.open(path, flags, 0o644)
    except OSError as err:
        raise MicrolatheError(f"{path}: cannot write it ({_why(err)})") from None
    if not stat.S_ISREG(os.fstat(fd).st_mode):
        os.close(fd)
        raise MicrolatheError(f"{path} is not a regular file")
    os.set_blocking(fd, True)
    return fd


def _why(err: OSError) -> str:
    import errno

    if err.errno == errno.ELOOP:
        return "it is a symbolic link"
    if err.errno == errno.EISDIR:
        return "it is a folder"
    return err.strerror or str(err)



@contextlib.contextmanager
def replacing(path: Path | str, mode: str = "w", **open_kwargs):
    """A file object whose contents become ``path`` when the block ends: written to a new
    file beside it (created exclusively, so no symbolic link is followed), then renamed over
    ``path``. A link planted at ``path`` after the outputs were checked is replaced, never
    written through; a write that fails (the disk full) leaves ``path`` as it was and raises
    the ``OSError``."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=".microlathe-", suffix=".part")
    try:
        with os.fdopen(fd, mode, **open_kwargs) as f:
            yield f
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def replace_text(path: Path | str, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` as :func:`replacing` does."""
    with replacing(path, "w", encoding="utf-8", newline="") as f:
        f.write(text)
    return Path(path)


def save_figure(fig, path: Path | str, **savefig_kwargs) -> Path:
    """``fig.savefig`` into ``path`` as :func:`replacing` writes it (the format from the
    name's suffix, as matplotlib takes it from a name)."""
    fmt = Path(path).suffix.lstrip(".") or None
    with replacing(path, "wb") as f:
        fig.savefig(f, format=fmt, **savefig_kwargs)
    return Path(path)
