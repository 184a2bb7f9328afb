"""Test-only: put first on ``PYTHONPATH`` with ``MICROLATHE_TEST_STARTED=FILE``, it touches FILE
once the interpreter's own start-up (``site`` and every ``.pth`` file) is done, so a test can time
a signal from the moment the program's code begins. A Ctrl-C before that moment is the
interpreter's own ("Fatal Python error: init_import_site"), which no program can handle."""
import os

_marker = os.environ.get("MICROLATHE_TEST_STARTED")
if _marker:
    with open(_marker, "a"):
        pass
