"""The ``view`` command: a recording opened in the rerun viewer."""

from __future__ import annotations

import sys

from microlathe_sim.commands.base import Command
from microlathe_sim.errors import MicrolatheError
from microlathe_sim.files import input_file


class NoDisplay(MicrolatheError):
    """The viewer cannot open a window here (exit code 1: not a usage error)."""

    exit_code = 1
    label = ""


def _arguments(p) -> None:
    p.add_argument("path", metavar="PATH", help="the .rrd recording")
    p.add_argument("--web", action="store_true",
                   help="serve the web viewer instead of opening a window, on this machine "
                        "only (127.0.0.1) unless --bind says otherwise")
    p.add_argument("--bind", metavar="ADDRESS", default="127.0.0.1",
                   help="with --web: the address the viewer listens on (default 127.0.0.1, "
                        "this machine only; 0.0.0.0 or :: opens it to the network)")


def run_view(args, outcome) -> dict:
    import os
    import shutil
    import subprocess

    path = input_file(args.path, "recording")
    with open(path, "rb") as f:
        head = f.read(4)
    if not (len(head) == 4 and head[:3] == b"RRF" and head[3:].isdigit()):
        raise MicrolatheError(f"recording {path} is not a rerun recording (an .rrd file "
                              f"starts with RRF and a version digit; this one with {head!r})")
    exe = shutil.which("rerun")
    cmd = [exe] if exe else [sys.executable, "-m", "rerun"]
    if args.web:
        cmd += ["--web-viewer", "--bind", bind_address(args.bind), str(path)]
    else:
        has_display = sys.platform in ("darwin", "win32") or bool(
            os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))
        if not has_display:
            raise NoDisplay(
                f"no display here (DISPLAY and WAYLAND_DISPLAY are unset); open the recording "
                f"on a machine with one: rerun {path}  (or here, in a browser: "
                f"microlathe view --web {path})")
        cmd += [str(path)]
    subprocess.run(cmd, check=False)
    return {}


def bind_address(text: str) -> str:
    """``text`` if it is an IP address (rerun's --bind takes no host name), else one error."""
    import ipaddress

    try:
        return str(ipaddress.ip_address(text))
    except ValueError:
        raise MicrolatheError(f"--bind must be an IP address such as 127.0.0.1 or ::1, got "
                              f"'{text}'") from None


VIEW = Command(
    "view", "open a recording in the rerun viewer",
    "Open a .rrd recording in the rerun viewer. Without a display, say so and print the "
    "command to open it elsewhere.", _arguments, run_view, prints="none",
    preload=("rerun",))
