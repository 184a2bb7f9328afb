"""--params-file: a TOML file of --set values, applied before --set (which wins); each bad
entry is one line naming the file, the line and the name."""

import pytest
from helpers import microlathe

from microlathe_sim.errors import MicrolatheError
from microlathe_sim.settings import Settings, read_params_file


def _toml(tmp_path, text: str):
    path = tmp_path / "p.toml"
    path.write_text(text)
    return path


def test_both_forms_give_the_settings_of_the_same_set_values(tmp_path):
    """Quoted flat keys, dotted keys and tables: the same Settings as --set's (the oracle)."""
    path = _toml(tmp_path, '"guide.friction" = 0.25\nsim.friction = "stribeck"\n\n'
                           '[pi]\nkp = 0.4\n')
    got = Settings.parse([], params_file=path)
    want = Settings.parse(["guide.friction=0.25", "sim.friction=stribeck", "pi.kp=0.4"])
    assert got == want
    assert got.machine != Settings().machine and got.controllers["pi"] == {"kp": 0.4}


def test_set_wins_over_the_file(tmp_path):
    path = _toml(tmp_path, '[guide]\nfriction = 0.25\npreload_n = 2.0\n')
    got = Settings.parse(["guide.friction=0.3"], params_file=path)
    assert got.values["guide.friction"] == 0.3 and got.values["guide.preload_n"] == 2.0


@pytest.mark.parametrize("text, needle", [
    ('"guide.friction" = 0.25\n\n[guide]\nfrction = 0.2\n', ":4: unknown parameter "
                                                            "'guide.frction'"),
    ('[pi]\nkp = 0.4\nki = "fast"\n', ":3: pi.ki must be a number, got 'fast'"),
    ('"guide.friction" = 0.25\n[guide]\nfriction = 0.3\n', "guide.friction is given twice"),
    ('guide.friction = \n', ":1:18: not TOML: "),
])
def test_a_bad_entry_names_the_file_line_and_key(tmp_path, text, needle):
    path = _toml(tmp_path, text)
    with pytest.raises(MicrolatheError) as err:
        read_params_file(path)
    msg = str(err.value)
    assert msg.startswith(f"--params-file {path}:") and needle in msg and "\n" not in msg


def test_the_command_line_refuses_a_bad_file_in_one_line(tmp_path):
    path = _toml(tmp_path, '[guide]\nfrction = 0.2\n')
    out = microlathe("feed", "--params-file", path, check=False)
    assert out.returncode == 2
    assert out.stderr.strip() == (f"microlathe feed: error: --params-file {path}:2: unknown "
                                  "parameter 'guide.frction'" + out.stderr.strip().split(
                                      "'guide.frction'", 1)[1])
    missing = microlathe("run", "--trajectory", "step", "--controller", "pi",
                         "--params-file", tmp_path / "none.toml", check=False)
    assert missing.returncode == 2 and "cannot read it" in missing.stderr


@pytest.mark.parametrize("command", ["feed", "hold", "drive-curve", "run", "machine",
                                     "reproduce", "compare"])
def test_every_command_with_set_takes_a_params_file(command):
    from microlathe_sim.cli import build_parser

    sub = build_parser()._subparsers._group_actions[0].choices[command]
    options = {o for a in sub._actions for o in a.option_strings}
    assert "--set" in options and "--params-file" in options
