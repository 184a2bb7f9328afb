"""A user's controller is contained: an exit or an interrupt its own code raises (at import, in
its constructor, in ``update`` or ``reset``) is one error of that controller with exit code 2,
never the command's end with its code; a missing ``reset`` is no error, a raising one is one
line; a real Ctrl-C arriving while its code runs still stops the command (130)."""

import signal
import sys
import textwrap

import pytest
from helpers import microlathe

LAWS = textwrap.dedent('''
    import os
    import signal
    import sys


    class Base:
        def __init__(self, period_s=None):
            self.period_s = period_s

        def reset(self):
            pass

        def update(self, reference_um, measured_um):
            return 0.0


    class ExitsZero(Base):
        def update(self, reference_um, measured_um):
            sys.exit(0)


    class ExitsThree(Base):
        def update(self, reference_um, measured_um):
            sys.exit(3)


    class Interrupts(Base):
        def update(self, reference_um, measured_um):
            raise KeyboardInterrupt


    class ExitsInInit(Base):
        def __init__(self, period_s=None):
            sys.exit(5)


    class NoReset:
        __slots__ = ()

        def update(self, reference_um, measured_um):
            return 0.0


    class ResetRaises(Base):
        def reset(self):
            raise RuntimeError("my reset is broken")


    class ResetExits(Base):
        def reset(self):
            sys.exit(0)


    class ResetNotCallable(Base):
        reset = 5


    class CtrlC(Base):
        def update(self, reference_um, measured_um):
            os.kill(os.getpid(), signal.SIGINT)  # a real Ctrl-C, while the user's code runs
            return 0.0
''')


@pytest.fixture()
def laws(tmp_path, monkeypatch):
    """``laws`` and ``exits_at_import`` importable, a fresh import in every test."""
    (tmp_path / "laws.py").write_text(LAWS)
    (tmp_path / "exits_at_import.py").write_text("import sys\nsys.exit(0)\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    for name in ("laws", "exits_at_import"):
        sys.modules.pop(name, None)
    yield tmp_path
    for name in ("laws", "exits_at_import"):
        sys.modules.pop(name, None)


def _run(controller):
    # 0.05 s: ten servo periods, the shortest run that calls reset and update
    return microlathe("run", "--trajectory", "step", "--controller", controller,
                      "--duration", "0.05", check=False)


CONTAINED = [
    ("exits_at_import:Law", "cannot import module 'exits_at_import' (SystemExit(0) raised by "
                            "the controller's own code"),
    ("laws:ExitsInInit", "ExitsInInit(**{'period_s': 0.005}) failed: SystemExit(5) raised by"),
    ("laws:ExitsZero", "laws:ExitsZero: update() failed: SystemExit(0) raised by"),
    ("laws:ExitsThree", "laws:ExitsThree: update() failed: SystemExit(3) raised by"),
    ("laws:Interrupts", "laws:Interrupts: update() failed: KeyboardInterrupt() raised by"),
    ("laws:ResetRaises", "laws:ResetRaises: reset() failed: RuntimeError: my reset is broken"),
    ("laws:ResetExits", "laws:ResetExits: reset() failed: SystemExit(0) raised by"),
    ("laws:ResetNotCallable", "reset() failed: TypeError: its reset is a int, not a method"),
]


@pytest.mark.parametrize("controller, needle", CONTAINED, ids=[c for c, _ in CONTAINED])
def test_user_code_that_exits_or_interrupts_is_its_own_error(laws, controller, needle):
    """Exit code 2 (not the 0, 3 or 5 the code asked for, not 130), one line naming the
    controller and what its code raised, no traceback."""
    r = _run(controller)
    assert r.returncode == 2, (r.returncode, r.stderr)
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    assert needle in lines[0] and "interrupted" not in lines[0], lines[0]
    assert r.stdout == ""


def test_a_controller_without_reset_runs(laws):
    """reset is optional (a law without state), even on a class whose instances take no new
    attribute (``__slots__``)."""
    r = _run("laws:NoReset")
    assert r.returncode == 0, r.stderr
    assert "max_abs_error_um" in r.stdout


def test_a_real_ctrl_c_inside_user_code_is_still_ctrl_c(laws):
    """SIGINT sent to the process while the user's update runs: exit code 130, "interrupted"
    (the signal was received, so it is not the controller's own doing)."""
    # a shell that started the tests in the background may have set SIGINT to "ignored"
    # (Python then installs no handler): give this process the terminal's Ctrl-C
    old = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        r = _run("laws:CtrlC")
    finally:
        signal.signal(signal.SIGINT, old)
    assert r.returncode == 130, r.stderr
    assert r.stderr.strip().endswith("interrupted")


def test_the_help_says_user_code_has_no_time_limit():
    r = microlathe("run", "--help")
    assert "no time limit" in " ".join(r.stdout.split())


@pytest.mark.slow
def test_user_code_that_interrupts_in_a_study_is_a_failed_sample(laws):
    """In a study each sample whose controller raises KeyboardInterrupt or exits is a failed
    row naming it; the study goes on through every sample (not "interrupted", not exit 0)."""
    spec = laws / "s.toml"
    spec.write_text(textwrap.dedent('''
        method = "grid"
        samples = 2
        trajectory = "step"
        controller = "laws:Interrupts"
        duration_s = 0.02
        metrics = ["final_error_um"]
        [parameters]
        "guide.friction" = [0.15, 0.35]
    '''))
    out = laws / "o"
    r = microlathe("study", spec, "--out", out, "--workers", "1", "--no-progress", check=False)
    assert r.returncode == 3, r.stderr  # every sample failed
    assert "interrupted" not in r.stderr and "KeyboardInterrupt()" in r.stderr
    rows = (out / "results.csv").read_text().splitlines()[1:]
    assert len(rows) == 2 and all(",failed," in row for row in rows)


SPEC = textwrap.dedent('''
    method = "grid"
    samples = 2
    trajectory = "step"
    controller = "CONTROLLER"
    duration_s = 0.02
    metrics = ["final_error_um"]
    [parameters]
    "guide.friction" = [0.15, 0.35]
    [settings]
    "ctl.filename" = "OUTSIDE"
''')

NOT_CONTROLLERS = [
    # (controller of the spec, needle): each would construct a class that is no controller
    ("shelve:DbfilenameShelf", "'shelve' is not your module (Python's standard library"),
    ("collections:Counter", "'collections' is not your module"),
    ("microlathe_sim.files:Path", "is not your module"),
    ("reexport:DbfilenameShelf", "'DbfilenameShelf' is not a controller class (a class of "
                                 "module 'reexport'"),
    ("reexport:Mapping", "'Mapping' is not a controller class"),
]


@pytest.mark.parametrize("controller, needle", NOT_CONTROLLERS,
                         ids=[c for c, _ in NOT_CONTROLLERS])
def test_a_study_spec_names_controllers_never_arbitrary_classes(laws, controller, needle):
    """A spec whose controller names a standard-library class with an ``update`` (a shelf
    would create the file its ctl.filename names, anywhere), a class a user module merely
    imports, or one whose update is a mapping's: refused before any sample, nothing created;
    the first line says the spec runs user code."""
    (laws / "reexport.py").write_text(textwrap.dedent('''
        from shelve import DbfilenameShelf  # noqa: F401


        class Mapping(dict):
            def update(self, other=(), /, **kw):
                super().update(other, **kw)
    '''))
    sys.modules.pop("reexport", None)
    outside = laws / "outside" / "planted"
    (laws / "outside").mkdir()
    spec = laws / "s.toml"
    spec.write_text(SPEC.replace("CONTROLLER", controller).replace("OUTSIDE", str(outside)))
    r = microlathe("study", spec, "--out", laws / "o", "--no-progress", check=False)
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert "runs your code" in lines[0] and needle in lines[-1], lines
    assert len(lines) == 2 and "Traceback" not in r.stderr
    assert list((laws / "outside").iterdir()) == [] and not (laws / "o").exists()
    sys.modules.pop("reexport", None)


def test_a_study_of_a_user_controller_says_so_first_and_where_it_comes_from(laws):
    """The first line names the module; the second its file; a refused resume then ends it."""
    spec = laws / "s.toml"
    spec.write_text(SPEC.replace("CONTROLLER", "laws:Base").replace(
        '"ctl.filename" = "OUTSIDE"', ""))
    (laws / "o").mkdir()
    (laws / "o" / "results.csv").write_text("not,this,spec\n")
    r = microlathe("study", spec, "--out", laws / "o", "--resume", "--no-progress", check=False)
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 2 and len(lines) == 3, r.stderr
    assert "runs your code: module 'laws'" in lines[0]
    assert lines[1].endswith(str(laws / "laws.py")) and "columns do not match" in lines[2]


def test_what_counts_as_a_real_ctrl_c_where_it_cannot_be_counted(monkeypatch):
    """Outside the command line (Python's own SIGINT handler: the API, a notebook) a
    KeyboardInterrupt is taken as a real Ctrl-C; where SIGINT is ignored (a study's workers)
    it can only be code's own; an exit is never one."""
    import signal

    from microlathe_sim import interrupts

    monkeypatch.setattr(signal, "getsignal", lambda s: signal.default_int_handler)
    assert interrupts.real(KeyboardInterrupt()) and not interrupts.stops(KeyboardInterrupt())
    monkeypatch.setattr(signal, "getsignal", lambda s: signal.SIG_IGN)
    assert not interrupts.real(KeyboardInterrupt()) and interrupts.stops(KeyboardInterrupt())
    assert interrupts.stops(SystemExit(0)) and not interrupts.stops(ValueError())
