"""The fit's outputs: ``fitted.toml`` (flat ``"name" = value`` of the identified registry
names, a ``--set`` file), ``FIT.md`` (excitation, values with 95 % intervals, correlations,
couplings, validation), ``fit.json`` (all of it, with provenance) and ``fit.png`` (measured
against simulated before and after the fit, and the residuals).

Everything is written into a fresh folder beside ``--out`` and moved into place file by file
once complete: an interrupted write leaves nothing half-written in ``--out``.
"""

from __future__ import annotations

import math
import shutil
import tempfile
from pathlib import Path

import numpy as np

from microlathe_sim.files import replace_text, save_figure

FILES = ("fitted.toml", "FIT.md", "fit.json", "fit.png")


def _num(v, digits: int = 6) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-"
    return f"{v:.{digits}g}"


def render_toml(summary: dict) -> str:
    lines = ["# registry values fitted by microlathe fit (a --set file: NAME = value)"]
    for name in summary["not_identified"]:
        lines.append(f"# {name}: not identified, not written")
    lines += [f'"{n}" = {p["value"]!r}' for n, p in summary["params"].items()]
    return "\n".join(lines) + "\n"


def render_markdown(summary: dict) -> str:
    ok = summary["converged"]
    out = ["# Fit of registry parameters to encoder logs", "",
           "Converged." if ok else "**The fit did NOT converge** (the joint refinement ran out "
           "of evaluations): the values below are where it stopped.", ""]
    if summary.get("settings"):
        out += ["Held fixed in every rollout (`--set`): " + ", ".join(
            f"`{k}` = {v}" for k, v in summary["settings"].items()) + ".", ""]
    out += ["## Excitation", "",
           "| log | axis | cycles | fine | steps | saturated | reversals | speeds [mm/s] | "
           "move split at next sample |", "|---|---|---|---|---|---|---|---|---|"]
    for x in summary["excitation"]["axes"]:
        lo, hi = x["speeds_mm_s"]
        out.append(f"| {x['log']} | {x['axis']} | {x['cycles']} | {x['fine']} | {x['steps']} | "
                   f"{x['saturated']} | {x['reversals']} | {_num(lo, 3)}-{_num(hi, 3)} "
                   f"({x['speed_levels']} levels) | {_num(x['lag_fraction'], 3)} |")
    out += ["", "## Values", "", "| parameter | start | fitted | 95 % interval | sd (J'J) | "
            "sd (block bootstrap) |", "|---|---|---|---|---|---|"]
    for n, p in summary["params"].items():
        lo, hi = p["interval_95"]
        out.append(f"| `{n}` | {_num(p['start'])} | {_num(p['value'])} | [{_num(lo)}, "
                   f"{_num(hi)}] | {_num(p['sd_jtj'], 3)} | {_num(p['sd_bootstrap'], 3)} |")
    for n, w in summary["not_identified"].items():
        out.append(f"| `{n}` | {_num(w['kept'])} | not identified | {w['reason']} | | |")
    noise = summary["noise"]
    if summary.get("misfit"):
        out += ["", "**The residual is well above the encoder floor**: a local minimum or a "
                "model that cannot reproduce these logs; the intervals understate the error."]
    out += ["", f"Residual sigma {_num(noise['residual_sigma_um'], 3)} um per increment "
            f"(encoder floor {_num(noise['encoder_floor_um'], 3)} um); bootstrap blocks of "
            f"{noise['bootstrap_block']} samples.", ""]
    names = summary["correlation"]["names"]
    if names:
        out += ["## Correlations", "", "| | " + " | ".join(f"`{n}`" for n in names) + " |",
                "|---" * (len(names) + 1) + "|"]
        for n, row in zip(names, summary["correlation"]["matrix"], strict=True):
            out.append(f"| `{n}` | " + " | ".join(f"{v:+.2f}" for v in row) + " |")
        out.append("")
    if summary["couplings"]:
        out += ["Known couplings:", ""]
        for c in summary["couplings"]:
            corr = "" if c["correlation"] is None else f" (correlation {c['correlation']:+.2f})"
            out.append(f"- `{c['a']}` with `{c['b']}`: {c['why']}{corr}")
        out.append("")
    out += validation_markdown(summary["validation"])
    out += ["## Stages", "", "| stage | parameters | cost before | cost after | evaluations |",
            "|---|---|---|---|---|"]
    for s in summary["stages"]:
        out.append(f"| {s['name']} | {', '.join(s['params'])} | {_num(s['cost_before'], 4)} | "
                   f"{_num(s['cost_after'], 4)} | {s['evaluations']} |")
    prov = summary["provenance"]
    out += ["", "## Provenance", ""]
    out += [f"- log `{p['path']}` sha256 `{p['sha256']}`" for p in prov["logs"]]
    out += [f"- validation log `{p['path']}` sha256 `{p['sha256']}`" for p in prov["validate"]]
    out.append("- versions: " + ", ".join(f"{k} {v}" for k, v in prov["versions"].items())
               + f"; bootstrap seed {prov['bootstrap_seed']}; {summary['runs']} rollouts")
    return "\n".join(out) + "\n"


def validation_markdown(validation: dict) -> list[str]:
    out = ["## Validation", "", f"Method: {validation['method']}.", ""]
    if not validation["rows"]:
        return out
    out += ["| log | axis | NRMSE fit before [%] | after [%] | max error before [um] | after "
            "[um] | reversal peak before [um] | after [um] |", "|---|---|---|---|---|---|---|---|"]
    for r in validation["rows"]:
        b, a = r["before"], r["after"]
        out.append(f"| {r['log']} | {r['axis']} | {_num(b['nrmse_fit_pct'], 4)} | "
                   f"{_num(a['nrmse_fit_pct'], 4)} | {_num(b['max_error_um'], 4)} | "
                   f"{_num(a['max_error_um'], 4)} | {_num(b['reversal_peak_um'], 4)} | "
                   f"{_num(a['reversal_peak_um'], 4)} |")
    return [*out, ""]


def figure(data: dict, path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    series = [(i, r, a) for i, r in enumerate(data["replays"]) for a in r.measured_um]
    fig, axes = plt.subplots(2, len(series), figsize=(5 * len(series), 6), squeeze=False,
                             sharex="col")
    for j, (i, r, a) in enumerate(series):
        t = np.arange(r.n) * r.period_s
        y, b, f = r.measured_um[a], data["before"][i][a], data["after"][i][a]
        top, bottom = axes[0][j], axes[1][j]
        top.step(t, y, where="post", color="k", lw=1, label="logged encoder")
        top.plot(t, b, color="tab:orange", lw=1, label="simulated, start")
        top.plot(t, f, color="tab:blue", lw=1, label="simulated, fitted")
        top.set_title(f"{r.name} {a}")
        top.set_ylabel("position [um]")
        bottom.plot(t, b - y, color="tab:orange", lw=1, label="start")
        bottom.plot(t, f - y, color="tab:blue", lw=1, label="fitted")
        bottom.set_ylabel("simulated - logged [um]")
        bottom.set_xlabel("time [s]")
    axes[0][0].legend(fontsize=8)
    axes[1][0].legend(fontsize=8)
    fig.tight_layout()
    save_figure(fig, path, dpi=100)
    plt.close(fig)
    return path


def write_outputs(summary: dict, data: dict, folder: Path) -> list[Path]:
    """The four files in ``folder``, each moved in only once all are written."""
    from microlathe_sim.servo import dumps

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=".fit-", dir=folder))
    try:
        replace_text(tmp / "fitted.toml", render_toml(summary))
        replace_text(tmp / "FIT.md", render_markdown(summary))
        replace_text(tmp / "fit.json", dumps(summary, indent=2) + "\n")
        figure(data, tmp / "fit.png")
        paths = []
        for name in FILES:
            (tmp / name).replace(folder / name)
            paths.append(folder / name)
        return paths
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
