"""The controllers' names decoded in one place (microlathe_sim/controller_spec.py)."""

import re
import subprocess
import sys
from pathlib import Path

import pytest

from microlathe_sim.controller_spec import NAMES, ControllerSpec, cutting_names, parse
from microlathe_sim.errors import MicrolatheError

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("name, base, user, wrappers, families", [
    ("pi", "pi", None, (), {"pi"}),
    ("rm", "rm", None, (), {"rm"}),
    ("none", "none", None, (), set()),
    ("rm_adaptive", "rm_adaptive", None, (), {"rm"}),
    ("pi_ilc", "pi", None, ("ilc",), {"pi", "ilc"}),
    ("rm_dob", "rm", None, ("dob",), {"rm", "dob"}),
    ("rm_hc", "rm", None, ("hc",), {"rm"}),
    ("mypkg.mod:Mine", None, "mypkg.mod:Mine", (), {"ctl"}),
    ("mod:Mine+ilc", None, "mod:Mine", ("ilc",), {"ctl", "ilc"}),
])
def test_a_name_decodes_into_its_base_wrappers_and_settings(name, base, user, wrappers,
                                                            families):
    spec = ControllerSpec.parse(name)
    assert (spec.base, spec.user, spec.wrappers, set(spec.families)) == (base, user, wrappers,
                                                                         families)
    assert spec.learns == ("ilc" in wrappers)
    assert parse(spec) is spec  # a spec handed on is not decoded again


@pytest.mark.parametrize("name", ["pid", "rm_", "_ilc", "pi_r1", "rm_adaptive_ilc", "none_dob",
                                  "mod:", ":Cls", "mod:Cls+dob", "1mod:Cls", "mod:Cls:x", ""])
def test_an_unknown_name_is_one_error_naming_the_option_and_the_choices(name):
    with pytest.raises(MicrolatheError) as err:
        ControllerSpec.parse(name, "--controller")
    msg = str(err.value)
    assert msg.startswith(f"--controller: unknown controller '{name}'") and "\n" not in msg
    assert "rm_dob" in msg and "module:Name" in msg


def test_a_cut_refuses_learning_and_offers_the_force_rejection():
    assert "rm_r1" in cutting_names() and not any("ilc" in n for n in cutting_names())
    with pytest.raises(MicrolatheError, match="learns over the periods"):
        ControllerSpec.parse("mod:Cls+ilc", cutting=True)
    with pytest.raises(MicrolatheError, match="rm_r1 rejects a cut's forces"):
        ControllerSpec.parse("rm_r1")  # a trajectory has no cutting forces to reject
    assert ControllerSpec.parse("rm_r1", cutting=True).wrappers == ("r1",)


def test_every_offered_name_has_a_label_and_a_colour_of_its_own():
    from microlathe_sim.output import palette

    labels = [palette.name(n) for n in NAMES]
    colours = [palette.color(n) for n in NAMES]
    assert len(set(labels)) == len(NAMES) and len(set(colours)) == len(NAMES)
    assert all(re.fullmatch(r"#[0-9a-f]{6}", c) for c in colours)


def test_the_registry_loads_neither_scipy_nor_mujoco():
    code = ("import sys, microlathe_sim.controller_spec, microlathe_sim.settings; "
            "print(sorted(m for m in ('scipy', 'mujoco', 'numpy', 'matplotlib') "
            "if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         cwd=ROOT, check=True)
    assert out.stdout.strip() == "[]"
