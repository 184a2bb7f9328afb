"""Parameter sensitivity studies: ``microlathe study SPEC.toml``.

A TOML spec names a method (SALib's ``morris`` or ``sobol``; also ``oat``, one at a time, and a
full-factorial ``grid``), the run (trajectory, controller, duration, metrics) and the parameters
with their bounds, by the names of the registry (``microlathe_sim.settings``). Every sample is
one closed-loop run; samples run on a local process pool (default) or a Dask cluster
(``--scheduler tcp://HOST:PORT``). Workers receive the model XML and the parameter values, never
compiled models. Each finished sample is appended at once to ``DIR/results.csv``; ``--resume``
finishes an interrupted study without repeating or losing samples.

Spec (a minimal one)::

    method = "morris"        # morris | sobol | oat | grid
    samples = 4              # morris: trajectories r; sobol: base N (power of 2);
                             # oat: levels per parameter; grid: points per numeric parameter
    seed = 11
    trajectory = "step"      # linear | sine | step | circle
    controller = "rm"        # pi | rm | none
    duration_s = 0.3
    metrics = ["max_abs_error_um"]
    axis = "x"               # optional: the axis of the per-axis metrics (default x)
    num_levels = 4           # optional (morris)
    [parameters]
    "guide.friction" = [0.15, 0.35]          # numeric: [low, high]
    "rm.omega_n" = [200.0, 320.0]
    # grid only: a list of choices, e.g. "rm.discretization" = ["paper", "tustin"]
    [settings]               # optional: fixed values for every sample
    "encoder.noise_um" = 0.01

Holds ``spec`` (the TOML spec), ``sampling`` (the sample matrix), ``worker`` (one sample),
``store`` (results.csv and indices.csv), ``runners`` (local pool, Dask), ``analysis`` (the
indices), ``plots``, ``engine`` (:func:`run_study`) and ``robustness`` (each controller's
worst case, one study per controller, for ``microlathe compare --robustness``). It sits above
the experiments: it may import ``microlathe_sim.experiments``, ``settings``, ``machine`` and
``errors``, never the outputs or the command line.
"""

from microlathe_sim.study.analysis import analyse, format_table
from microlathe_sim.study.engine import StudyIncomplete, StudyInterrupted, run_study
from microlathe_sim.study.runners import DaskRunner, LocalRunner
from microlathe_sim.study.sampling import sample_matrix
from microlathe_sim.study.spec import METHODS, StudySpec, load_spec, parse_spec
from microlathe_sim.study.store import columns, read_results
from microlathe_sim.study.worker import evaluate

__all__ = ["METHODS", "DaskRunner", "LocalRunner", "StudyIncomplete", "StudyInterrupted",
           "StudySpec", "analyse", "columns", "evaluate", "format_table", "load_spec",
           "parse_spec", "read_results", "run_study", "sample_matrix"]
