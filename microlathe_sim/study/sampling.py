"""The sample matrix of a spec (SALib's Morris and Sobol designs, one at a time, a grid).
"""

from __future__ import annotations

import itertools

import numpy as np

from microlathe_sim.settings import REGISTRY
from microlathe_sim.study.spec import StudySpec


def sample_matrix(spec: StudySpec) -> list[dict]:
    """Rows of parameter values, in the method's order (SALib analyses depend on it)."""
    names = spec.names
    if spec.method == "morris":
        from SALib.sample import morris

        x = morris.sample(spec.problem(), spec.samples, num_levels=spec.num_levels,
                          seed=spec.seed)
        return [dict(zip(names, map(float, row), strict=True)) for row in x]
    if spec.method == "sobol":
        from SALib.sample import sobol

        x = sobol.sample(spec.problem(), spec.samples, calc_second_order=True, seed=spec.seed)
        return [dict(zip(names, map(float, row), strict=True)) for row in x]
    axes = []
    for n in names:
        b = spec.parameters[n]
        if isinstance(b[0], str | bool):
            axes.append(list(b))
        else:
            values = np.linspace(b[0], b[1], spec.samples)
            if REGISTRY[n].kind == "int":
                values = np.unique(np.round(values))
            axes.append([float(v) for v in values])
    if spec.method == "grid":
        return [dict(zip(names, combo, strict=True)) for combo in itertools.product(*axes)]
    # oat: the centre, then each parameter through its levels, the others at the centre
    centre = {n: (axes[i][len(axes[i]) // 2] if isinstance(axes[i][0], str | bool)
                  else 0.5 * (spec.parameters[n][0] + spec.parameters[n][1]))
              for i, n in enumerate(names)}
    rows = [dict(centre)]
    for i, n in enumerate(names):
        for v in axes[i]:
            row = dict(centre)
            row[n] = v
            rows.append(row)
    return rows
