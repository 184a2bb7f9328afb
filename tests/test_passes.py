"""Facing and grooving: each pass's depth along the tool's engagement, what `check` warns of
and `machine` refuses (the same passes), the cut's depth; a rapid within each slide's speed.

Geometry (the default G54, model/README.md): the tool point is the nose's lowest point, its
lathe Z is minus its axial position from the pin's face, and the 100 um nose reaches 100 um
either side of it. A facing pass with the tool at Z0.095 puts the nose's chuck side at
100 - 95 = 5 um past the face; a plunge to X0.99 is 1000 - 990 = 10 um deep.
"""

import json

import numpy as np
import pytest
from helpers import microlathe

from microlathe_sim import MicrolatheError, nc
from microlathe_sim.machining.passes import DEFAULT_STOCK, passes

HEAD = "G18 G21 G90 G94\nM3 S15000\nG4 P0.15\n"
FACE = HEAD + "G0 Z{z}\nG1 X0.8 F15\nG0 Z0.1\nG0 X1.005\nM5\nM30\n"  # the pass: line 5
GROOVE = HEAD + "G0 Z-1\nG1 X{x} F3\nG0 X1.005\nG0 Z0.1\nM5\nM30\n"  # the plunge: line 5
TURN = HEAD + "G0 X{x}\nG1 Z-0.4 F15\nG0 X1.005\nG0 Z0.1\nM5\nM30\n"  # the pass: line 5


def _depth(text: str) -> tuple[float, list]:
    prog = nc.parse(text, "p.ngc")
    found, refused = passes(prog, nc.plan(prog), DEFAULT_STOCK, 100.0)
    return float(found["depth_um"].max()), refused


def test_the_default_stock_is_the_models(machine):
    """``check`` reads the passes on DEFAULT_STOCK without compiling the machine: it is the
    compiled model's pin and tool, as the cut sees them."""
    from microlathe_sim.machining import Cutting, Surface

    stock = Cutting(machine, Surface(0.0, 1.0, 1, 1)).stock
    assert stock.r0_tool_um == pytest.approx(DEFAULT_STOCK.r0_tool_um, abs=1e-6)
    assert stock.a0_tool_um == pytest.approx(DEFAULT_STOCK.a0_tool_um, abs=1e-6)
    assert stock.r_stock_um == pytest.approx(DEFAULT_STOCK.r_stock_um, abs=1e-6)
    assert stock.stickout_um == pytest.approx(DEFAULT_STOCK.stickout_um, abs=1e-6)


@pytest.mark.parametrize("text, depth_um", [
    (FACE.format(z="0.095"), 5.0),  # axial: 100 - 95 (the radial depth reaches 200 um)
    (FACE.format(z="0.088"), 12.0),
    (TURN.format(x="0.995"), 5.0),  # radial: 1000 - 995
    # the plunge's last sample falls before its end: within one period of its 50 um/s feed
    (GROOVE.format(x="0.990"), 10.0),
])
def test_a_pass_is_as_deep_as_the_layer_it_removes(text, depth_um):
    """The depth along the engagement is the hand-computed one for facing, turning and a
    plunge (to the 0.5 um grid's reach; the plunge's end within one sample: 0.25 um), and
    none of them is refused."""
    got, refused = _depth(text)
    assert got == pytest.approx(depth_um, abs=0.26)
    assert refused == []


def test_check_and_machine_refuse_the_same_pass(machine, tmp_path):
    """A 25 um facing pass: `check` warns of it with its line and depth, and `machine`
    refuses it with the same message, before cutting; a 5 um one neither warns nor refuses.
    A turning pass with the spindle stopped is warned of and refused alike."""
    from microlathe_sim.experiments.cutting import machine_program

    cases = [(FACE.format(z="0.075"), "p.ngc:5: the cut is 25.0 um deep (along the tool's "
              "engagement)"),
             (TURN.format(x="0.995").replace("M3 S15000", "M5"),
              "p.ngc:5: the tool engages the workpiece while the spindle is stopped")]
    for text, needle in cases:
        path = tmp_path / "p.ngc"
        path.write_text(text)
        out = microlathe("check", path, "--json")
        assert out.returncode == 0, out.stderr  # a warning, not a problem of the program
        refused = json.loads(out.stdout)["machine_refuses"]
        assert len(refused) == 1 and needle in refused[0], refused
        with pytest.raises(MicrolatheError) as err:
            machine_program(path, "pi", machine=machine)
        assert str(err.value) == refused[0]
    path = tmp_path / "p.ngc"
    path.write_text(FACE.format(z="0.095"))
    assert json.loads(microlathe("check", path, "--json").stdout)["machine_refuses"] == []


@pytest.mark.slow
@pytest.mark.parametrize("text, depth_um", [(FACE.format(z="0.095"), 5.0),
                                            (GROOVE.format(x="0.990"), 10.0)])
def test_machine_faces_and_grooves_as_deep_as_programmed(machine, tmp_path, text, depth_um):
    """`machine` cuts the 5 um facing pass and the 10 um groove (it refused the face as
    "20.3 um deep" when depth was radial): the machined surface lies that far from the stock's
    nearest face (the face's end, the pin's radius), to within the tool's contour error (the
    servo's, which moves the nose off its path) and the surface grid's 0.1 um. The face has no
    turned length to measure: its roughness is not reported."""
    from microlathe_sim.experiments.cutting import machine_program

    path = tmp_path / "p.ngc"
    path.write_text(text)
    cut = machine_program(path, "rm", machine=machine)
    m = cut.metrics
    assert m["cut_depth_um"] == pytest.approx(depth_um, abs=m["contour_error_max_um"] + 0.1)
    assert m["surface_measured"] is False and "ra_um" not in m
    assert m["max_main_force_n"] > 0  # it cut


@pytest.mark.slow
def test_a_rapid_along_z_ends_on_its_reference(machine, tmp_path):
    """A 2 mm G0 along z, planned within z's own speed (380 um/s, the drive makes 380.7) and
    acceleration: RM's following error when the reference stops is under 1 um (planned at
    400 um/s on both slides, the error ramped to 99 um over the move's 5 s)."""
    from microlathe_sim.experiments.closed_loop import run_program

    path = tmp_path / "rapid.ngc"
    path.write_text("G18 G21 G90\nG0 Z-1.9\nM2\n")
    ex = run_program(path, "rm", machine=machine)
    e = ex.result.axes["z"].error_um
    end = int(round(ex.motion.duration_s / 0.005))
    assert abs(e[end]) < 1.0, e[end - 2:end + 3]
    assert np.max(np.abs(e)) < 5.0  # no ramp along the way (the steady lag is 2.5 um)
    assert ex.motion.duration_s == pytest.approx(2000 / 380 + 380 / 76000, rel=1e-3)
