"""Sensitivity indices from the results: Morris mu*, sigma; Sobol S1, ST; OAT and grid ranges.
"""

from __future__ import annotations

import json

import numpy as np

from microlathe_sim.study.spec import StudySpec
from microlathe_sim.study.store import index_columns


# -- analysis ------------------------------------------------------------------------------------
def metric_matrix(spec: StudySpec, rows: list[dict], results: dict[int, dict]):
    y = np.full((len(rows), len(spec.metrics)), np.nan)
    for i, r in results.items():
        if i < len(rows) and r["status"] == "ok":
            y[i] = [float(r[m]) for m in spec.metrics]
    return y


def analyse(spec: StudySpec, rows: list[dict], results: dict[int, dict]) -> list[dict]:
    """Sensitivity indices per parameter and metric (failed samples handled as documented:
    Morris drops the trajectories they belong to; Sobol needs every sample)."""
    y = metric_matrix(spec, rows, results)
    names = spec.names
    out = []
    if spec.method == "morris":
        from SALib.analyze import morris

        d = len(names)
        x = np.array([[r[n] for n in names] for r in rows])
        per = d + 1
        keep = [t for t in range(len(rows) // per)
                if np.all(np.isfinite(y[t * per:(t + 1) * per]))]
        idx = np.concatenate([np.arange(t * per, (t + 1) * per) for t in keep]) if keep \
            else np.array([], dtype=int)
        for j, m in enumerate(spec.metrics):
            if len(keep) < 2:
                out += [{"parameter": n, "metric": m, "mu_star": float("nan"),
                         "sigma": float("nan"), "mu": float("nan"),
                         "mu_star_conf": float("nan"), "note": "too few complete trajectories"}
                        for n in names]
                continue
            res = morris.analyze(spec.problem(), x[idx], y[idx, j], num_levels=spec.num_levels,
                                 seed=spec.seed)
            for k, n in enumerate(names):
                out.append({"parameter": n, "metric": m, "mu_star": float(res["mu_star"][k]),
                            "sigma": float(res["sigma"][k]), "mu": float(res["mu"][k]),
                            "mu_star_conf": float(res["mu_star_conf"][k]),
                            "trajectories": len(keep)})
    elif spec.method == "sobol":
        from SALib.analyze import sobol

        for j, m in enumerate(spec.metrics):
            if not np.all(np.isfinite(y[:, j])):
                out += [{"parameter": n, "metric": m, "S1": float("nan"), "S1_conf": float("nan"),
                         "ST": float("nan"), "ST_conf": float("nan"),
                         "note": "failed samples: Sobol indices need every sample"} for n in names]
                continue
            res = sobol.analyze(spec.problem(), y[:, j], calc_second_order=True, seed=spec.seed)
            for k, n in enumerate(names):
                out.append({"parameter": n, "metric": m, "S1": float(res["S1"][k]),
                            "S1_conf": float(res["S1_conf"][k]), "ST": float(res["ST"][k]),
                            "ST_conf": float(res["ST_conf"][k])})
    else:
        for j, m in enumerate(spec.metrics):
            for n in names:
                if spec.method == "oat":
                    sel = [i for i, r in enumerate(rows) if i > 0 and all(
                        r[o] == rows[0][o] for o in names if o != n)]
                else:
                    sel = list(range(len(rows)))
                groups: dict = {}
                levels = {rows[i][n] for i in sel}
                for i in sel:
                    if np.isfinite(y[i, j]):
                        groups.setdefault(rows[i][n], []).append(y[i, j])
                means = {k: float(np.mean(v)) for k, v in groups.items()}
                # a level with no successful sample makes the effect unknown, not zero
                known = len(means) == len(levels) and len(means) >= 2
                rng = max(means.values()) - min(means.values()) if known else float("nan")
                row = {"parameter": n, "metric": m, "main_effect_range": rng,
                       "levels_ok": len(means), "levels_total": len(levels),
                       "levels": json.dumps({str(k): v for k, v in means.items()})}
                numeric = [k for k in means if isinstance(k, int | float)
                           and not isinstance(k, bool)]
                if len(numeric) >= 2:
                    row["slope_per_unit"] = float(np.polyfit(numeric,
                                                             [means[k] for k in numeric], 1)[0])
                out.append(row)
    return out


def format_table(indices: list[dict], spec: StudySpec) -> str:
    cols = [c for c in index_columns(spec) if c != "levels"]
    lines = ["  ".join(f"{c:>18}" for c in cols)]
    for row in indices:
        cells = []
        for c in cols:
            v = row.get(c, "")
            cells.append(f"{v:>18.4g}" if isinstance(v, float) else f"{v!s:>18}")
        lines.append("  ".join(cells))
    return "\n".join(lines)
