"""Many machines at once: servo loops advanced in lockstep by one ``mujoco.batch.Batch``.

Each :class:`~microlathe_sim.servo.ServoLoop` keeps its own machine (its compiled model, with
the sample's parameters), encoders, controllers and drive planning, all in Python between
servo periods; the physics of every loop is stepped by one ``Batch`` (MuJoCo 4.1) over their
models (``Batch.set_models``), phase by phase: the loops yield the steps they need
(:meth:`ServoLoop.advance_steps`), and the runs that ask for the same number of steps at the
same moment are stepped in one call, on the batch's thread pool. MuJoCo documents the batch as
bit-identical to a loop over one ``MjData`` per simulation; ``tests/test_batch.py`` checks the
whole runs, array for array, against single runs.

A run that fails (a controller's error, a diverged simulation) is reported as that run's
error; the others go on.
"""

from __future__ import annotations

import collections
import time
from collections.abc import Mapping, Sequence

import mujoco
import mujoco.batch

from microlathe_sim.errors import MicrolatheError
from microlathe_sim.servo.loop import _BAD_QACC, ServoLoop
from microlathe_sim.servo.result import RunResult

_STATE = ("qpos", "qvel", "act", "ctrl", "qfrc_applied", "xfrc_applied", "plastic")
_OUTPUTS = ("sensordata", "ten_velocity")


class _Warning:
    def __init__(self) -> None:
        self.number = 0


class _Row:
    """One simulation of the batch as the servo loop reads and writes an ``MjData``: its state
    fields are live rows of the batch's arrays, its outputs those of the last call."""

    def __init__(self, arrays: Mapping, i: int) -> None:
        self._arrays, self._i = arrays, i
        self.warning = collections.defaultdict(_Warning)

    def __getattr__(self, name: str):
        if name in _STATE or name in _OUTPUTS:
            return self._arrays[name][self._i]
        raise AttributeError(name)

    @property
    def time(self) -> float:
        return float(self._arrays["time"][self._i])


def batch_key(model: mujoco.MjModel) -> tuple:
    """The sizes a batch's models must share (one MJCF compiled with different parameters
    shares them; pre-sliding on and off do not)."""
    m = model
    return (m.nq, m.nv, m.na, m.nu, m.ntendon, m.nplastic, m.nsensordata)


def run_batches(loops: Sequence[ServoLoop], controllers: Sequence[Mapping],
                references: Sequence[Mapping | None] | None = None, *,
                nthread: int = 1) -> list[RunResult | Exception]:
    """Each loop's run, those whose models share their sizes (:func:`batch_key`: pre-sliding
    on and off do not) stepped together on one :class:`BatchRun` a group: per loop, in
    order, its result or the error it raised."""
    n = len(loops)
    references = list(references) if references is not None else [None] * n
    groups: dict[tuple, list[int]] = {}
    for i, loop in enumerate(loops):
        groups.setdefault(batch_key(loop.machine.model), []).append(i)
    out: list[RunResult | Exception | None] = [None] * n
    for ids in groups.values():
        got = BatchRun([loops[i] for i in ids], nthread=nthread).run(
            [controllers[i] for i in ids], [references[i] for i in ids])
        for i, res in zip(ids, got, strict=True):
            out[i] = res
    return out  # type: ignore[return-value]


class BatchRun:
    """Run ``loops`` (servo loops on machines whose models have the same sizes, e.g. one MJCF
    compiled with different parameters) together.

    Args:
        loops: the servo loops, each on its own machine.
        nthread: threads of the batch (0: all CPUs). Inside a process pool that already uses
            every core, 1.
    """

    def __init__(self, loops: Sequence[ServoLoop], nthread: int = 1) -> None:
        if not loops:
            raise MicrolatheError("a batch needs at least one run")
        self.loops = list(loops)
        models = [loop.machine.model for loop in self.loops]
        if len({id(m) for m in models}) != len(models):
            raise MicrolatheError("each run of a batch needs its own machine (model)")
        if len({batch_key(m) for m in models}) != 1:
            raise MicrolatheError("the runs of a batch must have models of the same sizes "
                                  "(one MJCF compiled with different parameters)")
        self.nthread = nthread

    def run(self, controllers: Sequence[Mapping], references: Sequence[Mapping | None] | None
            = None) -> list[RunResult | Exception]:
        """Each loop's :meth:`ServoLoop.run`, together: a result or the error it raised."""
        n = len(self.loops)
        references = list(references) if references is not None else [None] * n
        if len(controllers) != n or len(references) != n:
            raise MicrolatheError(f"a batch of {n} runs needs {n} controllers and references")
        batch = mujoco.batch.Batch(self.loops[0].machine.model, nsim=n, nthread=self.nthread,
                                   persistent=True)
        batch.set_models([loop.machine.model for loop in self.loops])
        batch.reset()
        arrays = {f: batch.bind(f) for f in (*_STATE, *_OUTPUTS, "time")}
        rows = [_Row(arrays, i) for i in range(n)]
        out: list[RunResult | Exception | None] = [None] * n
        alive = []
        t0 = time.perf_counter()
        for i, loop in enumerate(self.loops):
            try:
                loop.reset(controllers[i], references[i], data=rows[i])
                alive.append(i)
            except Exception as err:  # noqa: BLE001 - this run failed, the others go on
                out[i] = err
        # MuJoCo's own warnings (its threads' "unstable" lines) are not printed: a blow-up
        # is found from the simulation's reset time and reported as that run's error
        previous = mujoco.get_mju_user_warning()
        mujoco.set_mju_user_warning(lambda message: None)
        try:
            while alive:
                steps = {}
                for i in list(alive):
                    loop = self.loops[i]
                    if loop.done:
                        alive.remove(i)
                        continue
                    try:
                        measured = loop.sample()
                        steps[i] = loop.advance_steps(loop._controller_commands(measured))
                    except Exception as err:  # noqa: BLE001
                        self._fail(i, err, out, alive)
                self._lockstep(batch, steps, rows, out, alive)
        finally:
            mujoco.set_mju_user_warning(previous)
        share = (time.perf_counter() - t0) / n
        for i, loop in enumerate(self.loops):
            if out[i] is None:
                loop._wall = share
                out[i] = loop.result()
        return out  # type: ignore[return-value]

    def _lockstep(self, batch, steps: dict, rows, out, alive) -> None:
        """Advance every run's period: the runs waiting for the same number of steps are
        stepped in one call, until every period is done."""
        waiting: dict[int, int] = {}
        for i, gen in list(steps.items()):
            self._next(i, gen, waiting, steps, out, alive)
        while waiting:
            groups: dict[int, list[int]] = collections.defaultdict(list)
            for i, nstep in waiting.items():
                groups[nstep].append(i)
            nstep, ids = min(groups.items(), key=lambda kv: kv[0])
            ids = sorted(ids)  # the batch takes its simulations in order; a run that stepped
            # alone before (another latency: other segment lengths) rejoins the dict at its end
            before = {i: rows[i].time for i in ids}
            batch.step(ids=ids, nstep=nstep)
            for i in ids:
                dt = float(self.loops[i].machine.model.opt.timestep)
                if rows[i].time < before[i] + 0.5 * nstep * dt:  # MuJoCo reset a blow-up
                    rows[i].warning[_BAD_QACC].number += 1
                del waiting[i]
                self._next(i, steps[i], waiting, steps, out, alive)

    def _next(self, i, gen, waiting, steps, out, alive) -> None:
        try:
            waiting[i] = next(gen)
        except StopIteration:
            steps.pop(i, None)
        except Exception as err:  # noqa: BLE001
            steps.pop(i, None)
            self._fail(i, err, out, alive)

    def _fail(self, i: int, err: Exception, out, alive) -> None:
        self.loops[i]._close()
        out[i] = err
        if i in alive:
            alive.remove(i)
