"""MachineLimits: the machine's travel, feed, spindle and pulse as parse, load and plan take
them (``limits=None``: the defaults, today's constants)."""

import pytest

from microlathe_sim import nc
from microlathe_sim.nc import MachineLimits, ProgramError, parse, plan
from microlathe_sim.nc.program import DEFAULT_LIMITS

MOVE = "G18 G21 G90 G94\nG1 X0.9 F12\nG1 Z-1.2\n"


def test_the_defaults_are_the_former_constants():
    """The former constants' names follow the defaults; the feed is the slower slide's (z's
    380 um/s, the shipped drive's: test_the_machines_limits_are_read_from_its_model)."""
    assert (DEFAULT_LIMITS.travel_um, DEFAULT_LIMITS.feed_limit_um_s,
            DEFAULT_LIMITS.spindle_max_rpm, DEFAULT_LIMITS.pulse_um) == \
        (nc.TRAVEL_UM, nc.FEED_LIMIT_UM_S, nc.SPINDLE_MAX_RPM, nc.PULSE_UM) == \
        (2500.0, 380.0, 15000.0, 0.1)
    assert DEFAULT_LIMITS.feed_limit_um_s == min(DEFAULT_LIMITS.axis_feed_um_s)
    with pytest.raises(AttributeError):
        DEFAULT_LIMITS.travel_um = 1.0  # frozen


def test_parse_follows_the_limits_given():
    assert parse(MOVE, limits=None).segments[0].feed_um_s == pytest.approx(200.0)
    with pytest.raises(ProgramError, match=r"travel \(\+/-1 mm"):
        parse(MOVE, limits=MachineLimits(travel_um=1000.0))
    slow = MachineLimits(feed_limit_um_s=10.0)
    prog = parse(MOVE, limits=slow)
    assert prog.segments[0].feed_um_s == 10.0
    assert "above the machine's 0.6 mm/min (0.01 mm/s), clamped" in prog.warnings[0]
    prog = parse("M3 S9000\nG0 X0.9\n", limits=MachineLimits(spindle_max_rpm=6000.0))
    assert prog.spindle[0].rpm == 6000.0 and "6000 rpm, clamped" in prog.warnings[0]


def test_plan_and_load_take_the_limits(tmp_path):
    path = tmp_path / "p.ngc"
    path.write_text(MOVE + "M2\n")
    prog = nc.load(path, limits=MachineLimits())
    coarse = plan(prog, limits=MachineLimits(pulse_um=1.0))
    assert (coarse.x_ref_um == coarse.x_ref_um.round()).all()
    fine = plan(prog)
    assert abs(fine.x_ref_um - fine.x_um).max() <= 0.05 + 1e-9


def test_the_machines_limits_are_read_from_its_model():
    """The experiments build the interpreter's limits from the compiled machine: the slide
    joints' range, each slide's speed as its drive makes it, the model's pulse, the motor's
    rated speed; for the shipped model they are the defaults that `microlathe check` (which
    compiles no machine) uses, and a model with a shorter slide gives a shorter travel."""
    import re

    from microlathe_sim import Machine
    from microlathe_sim.experiments.closed_loop import machine_limits
    from microlathe_sim.machine import default_model_path
    from microlathe_sim.nc import MachineLimits

    assert machine_limits(Machine.load()) == MachineLimits()
    xml = default_model_path().read_text()
    short = re.sub(r'range="-2\.5e-3 2\.5e-3"', 'range="-1e-3 1e-3"', xml)
    assert short != xml
    assert machine_limits(Machine.from_xml(short)).travel_um == pytest.approx(1000.0)


def test_each_slides_speed_is_what_its_drive_makes():
    """The limits' speeds are the drive's own, measured independently here: the open-loop
    full command over 100 cycles (``microlathe feed``'s run, five times as long as the limits'
    own and with its start left out) gives x and z speeds whose whole um/s are the limits'
    (the z slide, lighter, loses more of each step: docs/machine.md)."""
    from microlathe_sim import Machine
    from microlathe_sim.experiments.closed_loop import machine_limits
    from microlathe_sim.experiments.open_loop import feed
    from microlathe_sim.servo import RunConfig

    machine = Machine.load()
    limits = machine_limits(machine)
    for i, axis in enumerate(("x", "z")):
        _, run = feed(machine, RunConfig(duration_s=0.5), axis)
        true = run.axes[axis].true_um
        steady = (true[-1] - true[20]) / ((true.size - 21) * 0.005)
        # the limit is the speed to the um/s below: within 1 um/s, and never above it
        assert limits.axis_feed_um_s[i] <= steady < limits.axis_feed_um_s[i] + 1.0, axis
    assert limits.axis_feed_um_s[1] < limits.axis_feed_um_s[0] * 0.95  # z is 9 % slower
