"""Many machines at once (``BatchRun``, MuJoCo's ``mujoco.batch.Batch``): a batch gives, sample
for sample, the arrays of the same runs made one at a time; a failing run is reported as its
own error and the others finish."""

import numpy as np
import pytest

from controllers import PI, OpenLoop
from microlathe_sim import Machine, MachineParams, RunConfig, ServoLoop
from microlathe_sim.errors import MicrolatheError
from microlathe_sim.servo import BatchRun, full_stroke_command
from tests.helpers import make_mujoco_warn

PARAMS = [MachineParams(), MachineParams(guide_friction=0.3),
          MachineParams(pzt_stiffness_n_per_m=2e7, slide_mass_kg=0.02),
          MachineParams(guide_preload_n=4.0, encoder_resolution_um=0.125)]


def _jobs(duration_s=0.1, friction="native"):
    """Four different machines, each with its own run: PI on a 5 um step on x, open-loop
    full strokes on z (both axes move, so every model field the cycle writes is exercised)."""
    machines = [Machine.load(params=p) for p in PARAMS]
    cfg = RunConfig(duration_s=duration_s, seed=7, encoder_noise_um=0.01, friction=friction)
    loops = [ServoLoop(m, cfg) for m in machines]
    ctls = [{"x": PI(kp=0.2, ki=20.0, period_s=0.005),
             "z": OpenLoop(command=-full_stroke_command(m, cfg))} for m in machines]
    refs = [{"x": 5.0} for _ in machines]
    return machines, cfg, loops, ctls, refs


def _same(a, b):
    for axis in ("x", "z"):
        for field in ("reference_um", "measured_um", "true_um", "command", "mode", "move_um"):
            np.testing.assert_array_equal(getattr(a.axes[axis], field),
                                          getattr(b.axes[axis], field), err_msg=field)
    np.testing.assert_array_equal(a.qpos, b.qpos)
    np.testing.assert_array_equal(a.spindle_speed_rad_s, b.spindle_speed_rad_s)


def test_a_batch_of_four_machines_gives_the_arrays_of_four_single_runs():
    machines, cfg, loops, ctls, refs = _jobs()
    together = BatchRun(loops, nthread=2).run(ctls, refs)
    _, _, _, ctls1, refs1 = _jobs()
    for mach, got, ctl, ref in zip(machines, together, ctls1, refs1, strict=True):
        alone = ServoLoop(mach, cfg).run(ctl, references=ref)
        assert isinstance(got, type(alone))
        _same(got, alone)
    # the machines differ, so the runs do: the batch did not give every run one model
    assert not np.array_equal(together[0].axes["x"].true_um, together[1].axes["x"].true_um)
    assert together[0].axes["z"].true_um[-1] < -10.0  # z really fed, 2 um a cycle


def test_runs_whose_periods_split_differently_rejoin_the_batch_in_order():
    """Three runs, the middle one with another command latency: its cycles split into other
    segment lengths, so for a while the first and last step without it, then all three step
    together again in whatever order they came back (the batch refuses ids out of order: a
    fit's candidates moving the latency raised it). Each still equals its single run."""
    import dataclasses

    machines = [Machine.load(params=p) for p in PARAMS[:3]]
    base = RunConfig(duration_s=0.05, seed=3)
    cfgs = [base, dataclasses.replace(base, command_latency_s=1.1e-3), base]
    u = [full_stroke_command(m, c) for m, c in zip(machines, cfgs, strict=True)]

    def ctls():
        return [{"x": OpenLoop(command=v), "z": OpenLoop(command=-v)} for v in u]

    together = BatchRun([ServoLoop(m, c) for m, c in zip(machines, cfgs, strict=True)]
                        ).run(ctls())
    for mach, cfg, got, ctl in zip(machines, cfgs, together, ctls(), strict=True):
        assert not isinstance(got, Exception), got
        _same(got, ServoLoop(mach, cfg).run(ctl))


def test_a_batch_in_the_stribeck_mode_steps_one_step_at_a_time_alike():
    """The per-step friction mode yields single steps; the batch takes them in lockstep."""
    machines, cfg, loops, ctls, refs = _jobs(duration_s=0.03, friction="stribeck")
    together = BatchRun(loops[:2]).run(ctls[:2], refs[:2])
    _, _, _, ctls1, refs1 = _jobs(duration_s=0.03, friction="stribeck")
    for mach, got, ctl, ref in zip(machines[:2], together, ctls1, refs1, strict=False):
        _same(got, ServoLoop(mach, cfg).run(ctl, references=ref))


class _FailsAt:
    def __init__(self, k):
        self.k, self.n = k, 0

    def reset(self):
        self.n = 0

    def update(self, reference_um, measured_um):
        self.n += 1
        if self.n > self.k:
            raise ValueError("sensor cable cut")
        return 0.0


def test_a_failing_run_is_reported_as_its_error_and_the_others_finish():
    machines, cfg, loops, ctls, refs = _jobs()
    ctls[1] = {"x": _FailsAt(5)}
    got = BatchRun(loops).run(ctls, refs)
    assert isinstance(got[1], MicrolatheError)
    assert "axis x" in str(got[1]) and "sensor cable cut" in str(got[1])
    _, _, _, ctls1, refs1 = _jobs()
    for i in (0, 2, 3):
        _same(got[i], ServoLoop(machines[i], cfg).run(ctls1[i], references=refs1[i]))
    # the failed machine's model is left as it was found (clamps engaged)
    slots = machines[1].axis["x"].clamp_friction
    assert slots.read(machines[1].model) == pytest.approx(
        machines[1].design.clamp_engaged_friction_n)


def test_a_diverging_run_is_reported_and_the_others_finish():
    """A feed PZT damped at the top of its range (1e4 N s/m) diverges at the shipped timestep
    (the explicit damping's limit c dt / m < 2 is about 14 for the 1.8 g stage): MuJoCo resets
    that simulation, the batch reports it as diverged, naming the timestep; the others
    finish."""
    stiff = Machine.load(params=MachineParams(pzt_damping_n_s_per_m=1e4))
    ok = Machine.load()
    cfg = RunConfig(duration_s=0.05)
    loops = [ServoLoop(stiff, cfg), ServoLoop(ok, cfg)]
    u = full_stroke_command(ok, cfg)
    got = BatchRun(loops).run([{"x": OpenLoop(command=u)}, {"x": OpenLoop(command=u)}])
    assert isinstance(got[0], MicrolatheError) and "diverged" in str(got[0])
    _same(got[1], ServoLoop(ok, cfg).run({"x": OpenLoop(command=u)}))


def test_a_batch_refuses_models_of_other_sizes():
    with pytest.raises(MicrolatheError, match=r"same sizes \(one MJCF compiled with"):
        BatchRun([ServoLoop(Machine.load(), RunConfig(duration_s=0.01)),
                  ServoLoop(Machine.load(params=MachineParams(guide_presliding_um=0.0)),
                            RunConfig(duration_s=0.01))])


def test_a_batch_says_what_is_wrong_with_its_runs():
    """Each refusal names its cause: no run, two runs on one model, as many controllers (and
    references) as runs."""
    cfg = RunConfig(duration_s=0.01)
    with pytest.raises(MicrolatheError, match="a batch needs at least one run"):
        BatchRun([])
    shared = Machine.load()
    with pytest.raises(MicrolatheError, match=r"its own machine \(model\)"):
        BatchRun([ServoLoop(shared, cfg), ServoLoop(shared, cfg)])
    two = BatchRun([ServoLoop(Machine.load(), cfg), ServoLoop(Machine.load(), cfg)])
    for ctls, refs in (([{}], [None, None]), ([{}, {}], [None])):
        with pytest.raises(MicrolatheError, match="a batch of 2 runs needs 2 controllers"):
            two.run(ctls, refs)


def test_a_batch_gives_mujocos_warning_handler_back():
    """The batch silences MuJoCo's own warnings while it steps (a blow-up is found from the
    simulation's reset time instead); afterwards the handler the caller had is back, so later
    warnings are not lost."""
    import mujoco

    said = []
    handler = said.append
    previous = mujoco.get_mju_user_warning()
    mujoco.set_mju_user_warning(handler)
    try:
        BatchRun([ServoLoop(Machine.load(), RunConfig(duration_s=0.01))]).run([{}])
        assert mujoco.get_mju_user_warning() is handler
        # and it hears MuJoCo: a non-finite velocity is a warning of MuJoCo's own
        make_mujoco_warn()
    finally:
        mujoco.set_mju_user_warning(previous)
    assert len(said) == 1 and "unstable" in said[0]


def _square_all(many):
    return [x * x for (x,) in many]


def test_a_pool_runs_tasks_in_batches_and_returns_each_tasks_result_under_its_key():
    from microlathe_sim.experiments.parallel import TaskPool

    tasks = [(f"t{i}", (i,)) for i in range(7)]
    steps = []

    class Seen:
        def step(self, label):
            steps.append(label)

    with TaskPool(1) as pool:
        got = pool.run_batched(_square_all, tasks, Seen(), size=3)
    assert got == {f"t{i}": i * i for i in range(7)} and list(got) == [k for k, _ in tasks]
    assert steps == [k for k, _ in tasks]  # one progress step per task


@pytest.mark.parametrize("workers", [1, 2])
def test_jobs_give_each_result_when_asked_and_all_of_them_in_the_order_submitted(workers):
    """Jobs (reproduce's stages): a result waits only for what it needs; tasks submitted
    after a result was taken still run; every task's result under its key, in order; a
    task's error reaches the caller. Checked against the arithmetic itself."""
    import operator

    from microlathe_sim.experiments.parallel import Jobs, TaskPool

    steps = []

    class Seen:
        def step(self, label):
            steps.append(label)

    with TaskPool(workers) as pool:
        jobs = Jobs(pool, Seen())
        jobs.submit(pow, [("a", (2, 10)), ("b", (3, 3))])
        jobs.submit_batched(_square_all, [(f"s{i}", (i,)) for i in range(5)], size=2)
        assert jobs.result("a") == 1024
        jobs.submit(operator.add, [("c", (jobs.result("b"), 1))])  # a later stage
        got = jobs.all()
        assert got == {"a": 1024, "b": 27, **{f"s{i}": i * i for i in range(5)}, "c": 28}
        assert list(got) == ["a", "b", *(f"s{i}" for i in range(5)), "c"]
        assert sorted(steps) == sorted(got)  # one progress step per task
        with pytest.raises(ZeroDivisionError):
            jobs.submit(operator.truediv, [("bad", (1, 0))])
            jobs.result("bad")
        with pytest.raises(KeyError, match="no task 'never'"):
            jobs.result("never")


def test_run_trajectories_gives_what_run_trajectory_gives():
    """The batched experiments (compare, reproduce, studies) equal the single runs: same
    metrics to the last digit."""
    from microlathe_sim.experiments import run_trajectory
    from microlathe_sim.experiments.closed_loop import run_trajectories

    jobs = [{"trajectory": "step", "controller": "pi", "duration_s": 0.1},
            {"trajectory": "sine", "controller": "rm", "duration_s": 0.15,
             "settings": {"rm.discretization": "tustin"}}]
    together = run_trajectories([{**j, "machine": Machine.load()} for j in jobs])
    for job, ex in zip(jobs, together, strict=True):
        job = dict(job)
        alone = run_trajectory(job.pop("trajectory"), job.pop("controller"), **job)
        timing = ("wall_s", "rtf")  # the clock's, not the physics'
        assert {k: v for k, v in ex.metrics.items() if k not in timing} == {
            k: v for k, v in alone.metrics.items() if k not in timing}
        assert ex.metrics["axes"]


def test_run_trajectories_returns_a_failed_jobs_error_or_raises_it_when_asked():
    from microlathe_sim.experiments.closed_loop import run_trajectories

    jobs = [{"trajectory": "step", "controller": "pi", "duration_s": 0.02},
            {"trajectory": "step", "controller": "pi", "duration_s": 0.02, "axis": "y"}]
    got = run_trajectories([{**j, "machine": Machine.load()} for j in jobs])
    assert got[0].metrics["axes"]["x"]["max_abs_error_um"] > 0
    assert isinstance(got[1], MicrolatheError) and "unknown axis 'y'" in str(got[1])
    with pytest.raises(MicrolatheError, match="unknown axis 'y'"):
        run_trajectories([{**j, "machine": Machine.load()} for j in jobs], raise_errors=True)
