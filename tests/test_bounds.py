"""Sizes bounded before work, and one validation for ``run`` and studies: a timestep, servo
period or duration beyond what MuJoCo and memory take is refused up front with the limit
named; a study spec that ``run`` would refuse is refused before any sample; TOML too deep or
numbers too large are one line."""

import pytest
from helpers import microlathe

from microlathe_sim import MicrolatheError
from microlathe_sim.parameters import MAX_STEPS
from microlathe_sim.study import parse_spec
from microlathe_sim.study.spec import MAX_LEVELS

STEP = ["--trajectory", "step", "--controller", "pi"]
PROGRAM = "examples/step.ngc"

SIZES = [
    # (argv, needle); every case is refused before a machine is compiled
    (["run", *STEP, "--set", "sim.timestep_s=1e-13"], "sim.timestep_s must be >= 1e-08"),
    (["run", *STEP, "--set", "sim.timestep_s=1e-300"], "sim.timestep_s must be >= 1e-08"),
    (["feed", "--set", "sim.timestep_s=1e-13"], "sim.timestep_s must be >= 1e-08"),
    (["hold", "--set", "sim.timestep_s=1e-13"], "sim.timestep_s must be >= 1e-08"),
    (["drive-curve", "--set", "sim.timestep_s=1e-13"], "sim.timestep_s must be >= 1e-08"),
    (["reproduce", "--quick", "--set", "sim.timestep_s=1e-13"], "sim.timestep_s must be >= 1e-08"),
    (["machine", "--program", PROGRAM, "--set", "sim.timestep_s=1e-13"],
     "sim.timestep_s must be >= 1e-08"),
    (["feed", "--timestep", "1e-13"], "--timestep 1e-13: must be >= 1e-08"),
    # at the lowest timestep a long feed is more steps than a command may take
    (["feed", "--set", "sim.timestep_s=1e-8", "--duration", "20"],
     f"makes 2e+09 physics steps for 20 s, more than {MAX_STEPS:.0e}"),
    (["hold", "--set", "sim.timestep_s=1e-8", "--duration", "20"], "physics steps"),
    # the whole experiment (quick: about 37 s simulated) at 10 ns is 3.7e9 steps
    (["reproduce", "--quick", "--set", "sim.timestep_s=1e-8"],
     "physics steps for the experiment's"),
    (["run", "--trajectory", "sine", "--controller", "rm_ilc", "--set", "servo.period_s=1e-9"],
     "servo.period_s must be >= 0.005"),
    (["run", *STEP, "--set", "servo.period_s=1e-6"], "servo.period_s must be >= 0.005"),
    # a program as long as --max-duration allows would not fit: refused before it is read
    (["run", "--program", PROGRAM, "--controller", "pi", "--max-duration", "1e9"],
     "--max-duration 1e+09 s allows 4e+14 physics steps"),
    (["machine", "--program", PROGRAM, "--max-duration", "1e9"],
     "--max-duration 1e+09 s allows 4e+14 physics steps"),
]


@pytest.mark.parametrize("argv, needle", SIZES, ids=[" ".join(a) for a, _ in SIZES])
def test_sizes_beyond_the_limits_are_refused_before_work(tmp_path, argv, needle):
    """One line with the limit, exit code 2, nothing written in the folder it runs from."""
    argv = [a if a != PROGRAM else str(_root() / PROGRAM) for a in argv]
    if argv[0] == "reproduce":
        argv += ["--out", str(tmp_path / "o")]
    r = microlathe(*argv, check=False)
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    assert needle in lines[0], lines[0]
    assert list(tmp_path.iterdir()) == []


def _root():
    from helpers import CHECKOUT

    return CHECKOUT


SPEC = """\
method = "METHOD"
samples = 4
seed = 1
trajectory = "TRAJ"
controller = "CTL"
duration_s = DUR
metrics = ["max_abs_error_um"]
[parameters]
PARAMS
[settings]
SETTINGS
"""


def spec(method="morris", traj="step", ctl="rm", dur="0.3",
         params='"guide.friction" = [0.15, 0.35]', settings=""):
    return (SPEC.replace("METHOD", method).replace("TRAJ", traj).replace("CTL", ctl)
            .replace("DUR", dur).replace("PARAMS", params).replace("SETTINGS", settings))


RUN_WOULD_REFUSE = [
    # (spec text, key named, reason) -- each is what `microlathe run` refuses before work
    (spec(params='"ilc.lead" = [1, 9]', ctl="pi_ilc", traj="sine"), "ilc.lead",
     "is a whole number: morris samples fractions"),
    (spec(method="grid", params='"rm.order" = [1, 5]'), "rm.order",
     "rm.order must be one of 1, 2, 3"),
    (spec(ctl="pi", params='"rm.omega_n" = [200.0, 320.0]'), "rm.omega_n",
     "applies to the rm controllers, not to controller = \"pi\""),
    (spec(ctl="pi", settings='"rm.omega_n" = 300.0'), "rm.omega_n", "applies to the rm"),
    (spec(params='"guide.static_ratio" = [1.2, 2.0]'), "guide.static_ratio",
     "simulated only by the Stribeck friction mode"),
    (spec(dur="0.001"), "duration_s", "must be at least one servo period (0.005 s)"),
    (spec(dur="1e-300"), "duration_s", "must be at least one servo period"),
    (spec(settings='"servo.period_s" = 0.1', dur="0.05"), "duration_s",
     "at least one servo period (0.1 s)"),
    (spec(settings='"servo.period_s" = 1e-9'), "servo.period_s", "must be >= 0.005"),
    (spec(params='"servo.period_s" = [1e-9, 0.01]'), "servo.period_s", "must be >= 0.005"),
    (spec(ctl="pi_ilc"), "controller", "learns over the periods of a periodic reference"),
    (spec(settings='"sim.timestep_s" = 1e-8', dur="600"), "duration_s",
     "6e+10 physics steps a sample"),
]


@pytest.mark.parametrize("text, key, needle", RUN_WOULD_REFUSE,
                         ids=[f"{k}: {n[:30]}" for _, k, n in RUN_WOULD_REFUSE])
def test_a_spec_run_would_refuse_is_refused_before_any_sample(text, key, needle):
    """The study spec's line and key are named, with run's own reason."""
    with pytest.raises(MicrolatheError) as err:
        parse_spec(text, "s.toml")
    message = str(err.value)
    assert message.startswith("s.toml:") and f"{key}:" in message and needle in message, message
    assert "\n" not in message


def test_the_refused_values_run_accepts_are_accepted():
    """The other side of each check: the same specs, made what run accepts, parse."""
    for text in (spec(params='"ilc.lead" = [1, 9]', ctl="pi_ilc", traj="sine", method="grid"),
                 spec(method="grid", params='"rm.order" = [1, 3]'),
                 spec(params='"guide.static_ratio" = [1.2, 2.0]',
                      settings='"sim.friction" = "stribeck"'),
                 spec(dur="0.005"), spec(ctl="pi_ilc", traj="sine"),
                 spec(settings='"sim.timestep_s" = 1e-8', dur="10")):
        parse_spec(text)


TOML = [
    # (spec text, needle)
    ("samples = " + "9" * 30 + "\n", "an integer beyond 64 bits"),
    ("seed = " + "9" * 5000 + "\n", "a number too long"),
    ("x = " + "[" * 5000 + "]" * 5000 + "\n", "nested too deeply"),
    ("[a]\n" * 1 + "b = {" * 3000 + "}" * 3000 + "\n", "nested too deeply"),
    (spec().replace("samples = 4", "samples = 10000000000000000000"), "beyond 64 bits"),
    (spec().replace("seed = 1", "seed = 4294967296"), "seed: must be an integer from 0"),
    ("num_levels = 500000000000000000\n" + spec(), "num_levels: must be an even integer"),
    (f"num_levels = {MAX_LEVELS + 2}\n" + spec(), f"from 2 to {MAX_LEVELS}"),
    (spec(params='"guide.friction" = [0.15, 1e400]'), "got inf"),
]


@pytest.mark.parametrize("text, needle", TOML, ids=[n for _, n in TOML])
def test_toml_too_deep_or_numbers_too_large_are_one_line(text, needle):
    with pytest.raises(MicrolatheError) as err:
        parse_spec(text, "s.toml")
    assert needle in str(err.value) and "\n" not in str(err.value), str(err.value)


@pytest.mark.parametrize("text, needle", [
    ('"guide.friction" = ' + "9" * 5000 + "\n", "a number too long"),
    ("x = " + "[" * 5000 + "]" * 5000 + "\n", "nested too deeply"),
    ('"guide.friction" = ' + "9" * 30 + "\n", "guide.friction must be <= 2"),
])
def test_a_params_file_too_deep_or_too_long_is_one_line(tmp_path, text, needle):
    f = tmp_path / "p.toml"
    f.write_text(text)
    r = microlathe("feed", "--params-file", f, check=False)
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0], r.stderr
