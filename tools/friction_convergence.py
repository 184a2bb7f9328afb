"""The mean step against the independent references of tests/reference_axis.py, per timestep.

Hysteresis off, no command latency, open loop; x and z at 1/4, 1/2 and full stroke. Two tables:
rigid Coulomb contacts (``guide.presliding_um=0``) against the rigid reference, and the shipped
pre-sliding contacts (two Maxwell-slip elements, MuJoCo's elasto-plastic tendons) against the
exact Maxwell-slip law; each at the shipped timestep and finer ones, then the presets. A cell is
simulator minus reference: per cent of the step for full and half strokes, nanometres for the
quarter (its step is a few nanometres). ``--write`` puts the table into model/README.md
("Timestep and solver", between its friction_convergence markers), where
tests/test_friction_reference.py checks the default preset's row against its own run, and the
presets' rows into README.md (its presets markers).

    python tools/friction_convergence.py [--divisors 1 2 4] [--integrators] [--strides]
                                         [--write]
    python tools/friction_convergence.py --try-strides 1,2,4,2 1,4,2,2 [--timestep 2.5e-6]
                                         [--damping-scale 0.1]

``--integrators`` adds a second table: the pre-sliding machine at 5 us under each of MuJoCo's
integrators, full strokes (the choice of Euler, model/README.md). ``--strides`` adds the phase
strides (``sim.phase_strides``: each drive phase stepped at a multiple of the 2.5 us timestep)
beside the elements' stick/slip changes per phase (the choice of the shipped 1,2,2,2).
``--try-strides`` prints the strokes under any strides (and ``--damping-scale``: the PZT's
damping scaled in both solvers, to see which part of the error it makes); nothing written.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT), str(ROOT / "tests"), str(ROOT / "tools")]

from readme_blocks import write_block  # noqa: E402
from reference_axis import mean_step_um, presliding_mean_step_um  # noqa: E402
from test_friction_reference import CYCLES, SKIP, design_axis, simulated_step_um  # noqa: E402

from microlathe_sim import Machine, MachineParams  # noqa: E402

CASES = [(axis, fraction) for axis in ("x", "z") for fraction in (0.25, 0.5, 1.0)]
README = ROOT / "model" / "README.md"
MAIN_README = ROOT / "README.md"
PRESET_NAMES = ("default", "reference", "coarse", "fast")
INTEGRATORS = ("Euler", "implicitfast", "implicit", "discrete", "RK4")
STRIDES = ("1,1,1,1", "2,2,2,2", "2,1,1,1", "1,2,1,1", "1,1,2,1", "1,1,1,2", "1,2,2,2")
"""The phase strides compared (``--strides``): every phase at 2.5 us, every one at 5 us, one
phase at a time at 5 us, and the shipped (the release at 2.5 us, the rest at 5 us)."""
SHIPPED_STRIDES = "1,2,2,2"


def row(machine: Machine, rigid: bool, cache: dict) -> list[str]:
    cells = []
    for axis, fraction in CASES:
        step, move = simulated_step_um(machine, axis, fraction)
        key = (rigid, axis, fraction)
        if key not in cache:
            design = design_axis(machine, axis)
            cache[key] = (mean_step_um(design, move, CYCLES, SKIP) if rigid
                          else presliding_mean_step_um(design, move, CYCLES, SKIP))
        ref = cache[key]
        cells.append(f"{(step - ref) * 1e3:+.2f} nm" if fraction < 0.5
                     else f"{(step / ref - 1) * 100:+.3f} %")
    return cells


def preset_table(lines: list[str]) -> list[str]:
    """The README's short table: each preset's full and quarter steps, from ``lines``."""
    out = ["| `sim.preset` | contacts, timestep | full step x / z | quarter step x / z |",
           "|---|---|---|---|"]
    for line in lines:
        if not line.startswith("| preset "):
            continue
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        name, how = cells[0].removeprefix("preset ").split(" ", 1)
        out.append(f"| `{name}` | {how.strip('()')} | {cells[3]} / {cells[6]} | "
                   f"{cells[1]} / {cells[4]} |")
    return out


def table(divisors) -> list[str]:
    shipped_dt = Machine.load().timestep_s
    lines = ["| contacts, stepping | x, 1/4 stroke | x, 1/2 | x, full | z, 1/4 | z, 1/2 | "
             "z, full |", "|---|---|---|---|---|---|---|"]
    cache: dict = {}
    for rigid in (True, False):
        name = "rigid" if rigid else "pre-sliding"
        for n in divisors:
            # an explicit timestep steps every phase at it (no phase strides)
            params = MachineParams(pzt_hysteresis=False, timestep_s=shipped_dt / n,
                                   **({"guide_presliding_um": 0.0} if rigid else {}))
            label = f"{name}, {shipped_dt / n * 1e6:g} us" + (
                " (shipped)" if n == 1 and rigid else " every phase" if not rigid else "")
            lines.append(f"| {label} | " + " | ".join(row(Machine.load(params=params), rigid,
                                                          cache)) + " |")
            print(lines[-1], flush=True)
    for preset in PRESET_NAMES:
        machine = Machine.load(params=MachineParams(pzt_hysteresis=False, preset=preset))
        rigid = machine.design.guide_presliding_m == 0
        label = (f"preset {preset} ({'rigid' if rigid else 'pre-sliding'}, "
                 f"{_stepping(machine)})")
        lines.append(f"| {label} | " + " | ".join(row(machine, rigid, cache)) + " |")
        print(lines[-1], flush=True)
    exact = [f"{a} {f:g}: {cache[(False, a, f)]:.5f}" for a, f in CASES]
    lines += ["", "Exact Maxwell-slip steps [um], 20 cycles after the first 4: "
              + ", ".join(exact) + "."]
    return lines


def _stepping(machine: Machine) -> str:
    """The machine's steps in words: "5 us", or "2.5 us release, 5 us other phases"."""
    dt = machine.timestep_s * 1e6
    steps = [f * dt for f in machine.phase_strides]
    if len(set(steps)) == 1:
        return f"{steps[0]:g} us"
    others = (f"{steps[1]:g} us" if len(set(steps[1:])) == 1
              else "/".join(f"{h:g}" for h in steps[1:]) + " us")
    return f"{steps[0]:g} us release, {others} other phases"


def transitions(machine: Machine, axis: str, cycles: int = 20) -> list[int]:
    """Stick/slip changes of the axis's pre-sliding elements in each drive phase over
    ``cycles`` full-stroke cycles: the elements' anchors (``mjData.plastic``) stepped one
    timestep at a time, each phase's drive set as the servo loop sets it."""
    import mujoco
    import numpy as np

    from microlathe_sim import RunConfig
    from microlathe_sim.machine.drive import StepFeedDrive
    from microlathe_sim.servo import full_stroke_command

    m, d = machine.model, mujoco.MjData(machine.model)
    mujoco.mj_forward(m, d)
    cfg = RunConfig(duration_s=cycles * machine.cycle_period_s, hysteresis=False,
                    command_latency_s=0.0, drive_sequence="threshold")
    res = cfg.resolve(machine)
    drive = StepFeedDrive(machine.design, phase_s=machine.cycle_period_s / 4,
                          command_gain_um=res.command_gain_um,
                          fine_threshold_um=res.fine_threshold_um, hysteresis=False,
                          sequence="threshold")
    ids = machine.axis[axis]
    plastic = np.array([m.tendon_plasticadr[i] for i in
                        (*ids.main_friction.tendons, *ids.clamp_friction.tendons)])
    on, off = machine.design.clamp_engaged_friction_n, machine.design.clamp_released_friction_n
    counts, before, slipping = [0, 0, 0, 0], d.plastic[plastic].copy(), None
    u = full_stroke_command(machine, cfg)
    for _ in range(cycles):
        plan = drive.plan(u)  # the drive keeps its extension from cycle to cycle
        for j in range(4):
            d.ctrl[ids.feed_actuator] = plan.rates_m_s[j]
            ids.clamp_friction.write(m, on if plan.clamp[j] else off)
            for _ in range(machine.steps_per_phase):
                mujoco.mj_step(m, d)
                now = d.plastic[plastic].copy()
                slips = np.abs(now - before) > 1e-16
                if slipping is not None:
                    counts[j] += int(np.count_nonzero(slips != slipping))
                before, slipping = now, slips
    return counts


def stride_table(cache: dict | None = None) -> list[str]:
    """Full and quarter strokes of the pre-sliding machine under each of :data:`STRIDES`."""
    cache = {} if cache is None else cache
    lines = ["| `sim.phase_strides` (x 2.5 us unless said) | physics steps a cycle | "
             "x, 1/4 stroke | x, full | z, 1/4 | z, full |", "|---|---|---|---|---|---|"]
    shipped_dt = Machine.load().timestep_s
    # the strides, then the shipped ones on finer timesteps (their convergence)
    for strides, n in [*((s, 1) for s in STRIDES), (SHIPPED_STRIDES, 2), (SHIPPED_STRIDES, 4)]:
        machine = Machine.load(params=MachineParams(pzt_hysteresis=False, phase_strides=strides,
                                                    timestep_s=shipped_dt / n))
        cells = []
        for axis in ("x", "z"):
            for fraction in (0.25, 1.0):
                step, move = simulated_step_um(machine, axis, fraction)
                key = (False, axis, fraction)
                if key not in cache:
                    cache[key] = presliding_mean_step_um(design_axis(machine, axis), move,
                                                         CYCLES, SKIP)
                ref = cache[key]
                cells.append(f"{(step - ref) * 1e3:+.2f} nm" if fraction < 0.5
                             else f"{(step / ref - 1) * 100:+.3f} %")
        label = (f"{strides} (shipped)" if strides == SHIPPED_STRIDES and n == 1 else strides
                 if n == 1 else f"{strides} x {shipped_dt / n * 1e6:g} us")
        lines.append(f"| {label} | {machine.physics_steps_per_cycle()} | "
                     + " | ".join(cells) + " |")
        print(lines[-1], flush=True)
    fine = Machine.load(params=MachineParams(pzt_hysteresis=False, phase_strides="1,1,1,1"))
    counts = {a: transitions(fine, a) for a in ("x", "z")}
    lines += ["", "Stick/slip changes of the axis's elements (main slide and clamping stage) "
              "in each phase, 20 full-stroke cycles at 2.5 us: "
              + "; ".join(f"{a}: " + ", ".join(f"phase {j} {c}" for j, c in enumerate(counts[a]))
                          for a in ("x", "z")) + "."]
    print(lines[-1], flush=True)
    return lines


def integrator_table(cache: dict | None = None) -> list[str]:
    """Full strokes of the pre-sliding machine at 5 us under each integrator [% of the step]."""
    import mujoco

    cache = {} if cache is None else cache
    lines = ["| integrator, 5 us | x, full | z, full |", "|---|---|---|"]
    for name in INTEGRATORS:
        machine = Machine.load(params=MachineParams(pzt_hysteresis=False, timestep_s=5e-6))
        machine.model.opt.integrator = getattr(mujoco.mjtIntegrator, f"mjINT_{name.upper()}")
        cells = []
        for axis in ("x", "z"):
            step, move = simulated_step_um(machine, axis, 1.0)
            key = (False, axis, 1.0)
            if key not in cache:
                cache[key] = presliding_mean_step_um(design_axis(machine, axis), move, CYCLES,
                                                     SKIP)
            cells.append(f"{(step / cache[key] - 1) * 100:+.2f} %")
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
        print(lines[-1], flush=True)
    return lines


def try_table(strides: list[str], timestep_s: float, damping_scale: float = 1.0) -> list[str]:
    """Full, half and quarter strokes of the pre-sliding machine under each of ``strides`` at
    the base ``timestep_s``, the feed PZTs' damping scaled by ``damping_scale`` in the
    simulator and the reference alike (where the first-order error comes from: the explicit
    damping, or the elements' transitions). Printed only, never written."""
    lines = [f"| `sim.phase_strides` x {timestep_s * 1e6:g} us, PZT damping x {damping_scale:g}"
             " | physics steps a cycle | x, 1/4 | x, 1/2 | x, full | z, 1/4 | z, 1/2 | z, full |",
             "|---|---|---|---|---|---|---|---|"]
    print("\n".join(lines), flush=True)
    cache: dict = {}
    for stride in strides:
        machine = Machine.load(params=MachineParams(pzt_hysteresis=False, phase_strides=stride,
                                                    timestep_s=timestep_s))
        for axis in ("x", "z"):
            machine.model.actuator_biasprm[machine.axis[axis].feed_actuator, 2] *= damping_scale
        lines.append(f"| {stride} | {machine.physics_steps_per_cycle()} | "
                     + " | ".join(row(machine, False, cache)) + " |")
        print(lines[-1], flush=True)
    return lines


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--divisors", type=int, nargs="+", default=[1, 2, 4])
    p.add_argument("--integrators", action="store_true",
                   help="also compare MuJoCo's integrators on the pre-sliding machine at 5 us")
    p.add_argument("--strides", action="store_true",
                   help="also compare phase strides (sim.phase_strides) and count the "
                        "elements' stick/slip changes per phase")
    p.add_argument("--write", action="store_true",
                   help="write the table into model/README.md between its markers")
    p.add_argument("--try-strides", nargs="+", metavar="S", default=None,
                   help="only print the strokes under these phase strides (e.g. 1,2,4,2) at "
                        "--timestep, nothing written")
    p.add_argument("--timestep", type=float, default=2.5e-6, metavar="S",
                   help="the base timestep of --try-strides [s] (default 2.5e-6)")
    p.add_argument("--damping-scale", type=float, default=1.0, metavar="F",
                   help="scale the feed PZTs' damping by F in the simulator and the reference "
                        "(--try-strides only)")
    args = p.parse_args()
    if args.try_strides:
        if args.write:
            p.error("--try-strides prints only; it cannot be combined with --write")
        try_table(args.try_strides, args.timestep, args.damping_scale)
        return
    lines = table(args.divisors)
    print("\n".join(lines[-2:]))
    integrators = integrator_table() if args.integrators else None
    strides = stride_table() if args.strides else None
    if args.write:
        writer = ("python tools/friction_convergence.py"
                  + (" --integrators" if integrators else "")
                  + (" --strides" if strides else "") + " --write")
        write_block(README, "friction_convergence", lines, writer)
        if integrators:
            write_block(README, "friction_integrators", integrators, writer)
        if strides:
            write_block(README, "friction_strides", strides, writer)
        write_block(MAIN_README, "presets", preset_table(lines), writer)
        print(f"wrote {README}, {MAIN_README}")


if __name__ == "__main__":
    main()
