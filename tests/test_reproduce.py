"""Identification and the shortened reproduce command, end to end."""

import re

import numpy as np
import pytest
import rerun.chunk as rc
from helpers import microlathe, strict_loads

from controllers import DirectForm, sampled_plant
from controllers.identification import fit_eq10, prbs
from microlathe_sim.experiments.reproduce import distinct_controllers


@pytest.mark.parametrize("alpha1, alpha2", [(6.67e-6, 0.0033), (2.0e-5, 0.005)])
def test_identification_recovers_eq_10_through_a_noisy_quantising_encoder(alpha1, alpha2):
    d = 0.005
    u = prbs(400, amplitude=0.8)
    num, den = sampled_plant(alpha1=alpha1, alpha2=alpha2, period_s=d)
    plant = DirectForm(num[1:], den)  # step(u(k)) -> y(k+1)
    y = np.concatenate([[0.0], [plant.step(uk) for uk in u[:-1]]])
    rng = np.random.default_rng(7)
    measured = 0.0625 * np.round((y + rng.normal(0.0, 0.02, y.size)) / 0.0625)
    fit = fit_eq10(u, measured, d)
    assert fit.alpha2 == pytest.approx(alpha2, rel=0.03)
    assert fit.alpha1 == pytest.approx(alpha1, rel=0.10)
    assert fit.fit_ratio > 0.9


def test_prbs_is_balanced_binary_and_deterministic():
    a, b = prbs(254, amplitude=0.8), prbs(254, amplitude=0.8)
    np.testing.assert_array_equal(a, b)
    assert set(np.unique(a)) == {-0.8, 0.8}
    assert abs(np.mean(a)) < 0.8 * 2 / 127 + 1e-12  # maximum-length: one more 1 than -1


def _cell(value):
    return f"{value:.3f}"


@pytest.mark.slow
def test_quick_reproduce_writes_every_file_and_the_report_matches_the_summary(tmp_path):
    out_dir = tmp_path / "rep"
    # 10 us steps (500 physics steps a drive cycle, the default's 1250): the files and the
    # report's agreement with the summary do not depend on the timestep
    proc = microlathe("reproduce", "--quick", "--out", str(out_dir), "--workers", "2", "--json",
                      "--rrd", str(out_dir / "reproduce.rrd"), "--set", "sim.timestep_s=1e-5",
                      "--seeds", "2")
    printed = strict_loads(proc.stdout)
    summary = strict_loads((out_dir / "summary.json").read_text())
    for name in ["REPORT.md", "summary.json", "identification.png", "scan.png", "linear.png",
                 "sine.png", "step.png", "circle.png"]:
        path = out_dir / name
        assert path.is_file() and path.stat().st_size > 1000, name
        if name.endswith(".png"):
            assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert printed["runs"] == summary["runs"]
    assert "progress" not in proc.stdout.lower()
    # the schema the issue names
    assert {"x", "z"} <= set(summary["identification"])
    for axis in ("x", "z"):
        ident = summary["identification"][axis]
        assert ident["alpha1"] > 0 and ident["alpha2"] > 0
    runs = {(r["trajectory"], r["controller"]): r for r in summary["runs"]}
    assert set(runs) >= {(t, c) for t in ("linear", "sine", "step", "circle")
                         for c in ("pi", "rm")}
    for r in runs.values():
        x = r["axes"]["x"]
        for key in ("max_abs_error_um", "rms_error_um", "steady_state_error_um",
                    "oscillation_pp_um"):
            assert np.isfinite(x[key])
    assert "radial_error_max_um" in runs[("circle", "pi")]
    assert set(runs[("circle", "rm")]["axes"]) == {"x", "z"}
    assert summary["wall_s"] > 0
    # the step bound counts at least what was simulated (every run of every seed)
    from microlathe_sim.experiments.reproduce import Plan

    simulated = sum(r["duration_s"] * len(r.get("per_seed", [0])) for r in summary["runs"])
    assert simulated <= Plan.quick().simulated_s(2)
    # every number in the report's tables equals the summary's
    report = (out_dir / "REPORT.md").read_text()
    # one column per distinct run: RM at the scan's best wn only when that is not 320
    ctrls = distinct_controllers(summary)
    best = summary["design"]["rm"]["omega_n_best"]
    assert ("rm_best" in ctrls) == (best != 320.0)
    rows = {}
    for line in report.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) == 4 + len(ctrls) and cells[0] in ("linear", "sine", "step", "circle"):
            rows[(cells[0], cells[1])] = [c.split(" [")[0] for c in cells[4:]]  # the median
    expect = {
        ("linear", "max following error after 0.1 s [um]"): ("linear", "tracking_max_abs_error_um"),
        ("linear", "RMS following error [um]"): ("linear", "rms_error_um"),
        ("sine", "max following error after 0.1 s [um]"): ("sine", "tracking_max_abs_error_um"),
        ("step", "steady-state error, mean of last 0.5 s [um]"): ("step", "steady_state_error_um"),
        ("step", "peak-to-peak oscillation, last 0.5 s [um]"): ("step", "oscillation_pp_um"),
    }
    for row, (traj, key) in expect.items():
        assert rows[row] == [_cell(runs[(traj, c)]["axes"]["x"][key]) for c in ctrls], row
    assert rows[("circle", "max radial error [um]")] == [
        _cell(runs[("circle", c)]["radial_error_max_um"]) for c in ctrls]
    for axis in ("x", "z"):
        ident = summary["identification"][axis]
        assert re.search(rf"\| {axis} \| {ident['alpha1']:.4g} \| {ident['alpha2']:.4g} \|",
                         report)
    # the friction block and the fine-positioning figures; a fine move of 0.1 um, below the rigid
    # dead band, moves the pre-sliding slide by part of the command (neither 0 nor all of it)
    fr = summary["friction"]
    assert fr["mode"] == "native" and fr["presliding_um"] > 0 and fr["static_ratio"] == 1.0
    fine = {f["commanded_um"]: f for f in summary["fine_positioning"]}
    assert 0.2 * 0.1 < fine[0.1]["moved_um"] < 0.9 * 0.1
    assert "pre-sliding" in report and "| 0.1 |" in report
    # --compare: the side-by-side table shows each run's own number under its own column
    import copy

    from microlathe_sim.output.report import render
    other = copy.deepcopy(summary)
    other["friction"]["presliding_um"] = 0.0
    for r in other["runs"]:
        if (r["trajectory"], r["controller"]) == ("linear", "pi"):
            r["axes"]["x"]["tracking_max_abs_error_um"] = 9.876
    side = render(summary, [("runs/other", other)])
    assert "**runs/other**: rigid Coulomb contacts" in side
    row = next(line for line in side.splitlines()
               if line.startswith("| PI, linear: max following error"))
    mine = runs[("linear", "pi")]["axes"]["x"]["tracking_max_abs_error_um"]
    assert row.endswith(f"| {_cell(mine)} | 9.876 |")
    # RM at the best wn is its own column only when it is another run than RM at 320
    same = copy.deepcopy(summary)
    same["design"]["rm"]["omega_n_best"] = 320.0
    table = [line for line in render(same).splitlines() if line.startswith("| linear |")]
    assert table and all(len(line.strip("|").split("|")) == 7 for line in table)
    assert "same run, shown once" in render(same)
    other = copy.deepcopy(summary)
    other["design"]["rm"]["omega_n_best"] = 280.0
    table = [line for line in render(other).splitlines() if line.startswith("| linear |")]
    assert table and all(len(line.strip("|").split("|")) == 8 for line in table)
    # the identification at the tests' operating point: the linear test's 0.5 um a period is
    # the command 0.5 / gain (each axis its own); a model of its own, printed beside the
    # paper's signal's
    gains = {"x": summary["machine"]["command_gain_um"],
             "z": summary["machine"]["command_gain_z_um"]}
    for axis in ("x", "z"):
        op = summary["identification"][axis]["at_operating_point"]
        assert op["command"] == pytest.approx(0.5 / gains[axis])
        assert op["alpha2"] > 0 and op["alpha2"] != summary["identification"][axis]["alpha2"]
    assert "## The model at the tests' operating point" in report
    # the sine read as peak to peak: PI and RM on the 10 um peak, in the claims table
    spp = summary["sine_peak_to_peak"]
    assert set(spp) == {"pi", "rm"} and all(v["tracking_max_abs_error_um"] > 0
                                           for v in spp.values())
    assert "the 20 um read as peak to peak" in report
    # the reference rows: the ideal Hd2 lags the 100 um/s ramp by 1.4 v / wn (analytic; its
    # transient has died by 0.1 s, wn t = 32), the ZOH eq. 10 loop of each controller is a
    # number of its own, the report prints both and the reversal's dv x T swing (1 um)
    ref = summary["reference_rows"]
    for c in ("pi", "rm", "rm_tustin"):
        row = ref["rows"]["linear"][c]
        assert row["ideal_hd2_ramp_max_abs_error_um"] == pytest.approx(1.4 * 100 / 320,
                                                                       rel=1e-3)
        assert 0 < row["paper_loop_ramp_max_abs_error_um"] < 5
        assert 0 < row["paper_loop_reversal_max_abs_error_um"] < 5
    assert ref["reversal_bound_um"] == pytest.approx(1.0)
    assert "| ideal Hd2, ramp max [um] | linear | 0.438 |" in report
    for run in (r for r in summary["runs"] if r["trajectory"] == "linear"):
        m = run["nominal_axes"]["x"]
        assert m["tracking_max_abs_error_um"] == pytest.approx(max(
            m["ramp_max_abs_error_um"], m["reversal_max_abs_error_um"]))
    # --seeds 2: the nominal run and one variant, each in the spread; the cell prints both
    assert summary["seeds"]["count"] == 2
    v0, v1 = summary["seeds"]["variants"]
    assert v0["encoder_noise_um"] == 0 and v1["encoder_noise_um"] > 0
    assert v0["alpha1"]["x"] != v1["alpha1"]["x"]
    for run in summary["runs"]:
        lo, hi = run["spread"]["axes"]["x"]["rms_error_um"]
        vals = [s["axes"]["x"]["rms_error_um"] for s in run["per_seed"]]
        assert len(vals) == 2 and lo == min(vals) and hi == max(vals)
        assert run["nominal_axes"]["x"]["rms_error_um"] == vals[0]
    assert re.search(r"\| linear \| RMS following error \[um\] \|  \|  \| [0-9.]+ \[[0-9.]+, "
                     r"[0-9.]+\] \|", report)
    # the report's explanation follows the pole it reads, not a fixed sentence
    for pole, words in ((1.2, "outside the unit circle"), (0.9, "does not explain it")):
        other = copy.deepcopy(summary)
        other["design"]["rm"]["max_pole_magnitude"]["rm"]["x"] = pole
        assert words in render(other)
    # one recording of every run from the parallel workers: each trajectory's PI and RM under
    # their own prefixes, every servo sample present
    reader = rc.RrdReader(str(out_dir / "reproduce.rrd"))
    rows = {}
    for ch in reader.store().stream():
        if ch.entity_path.endswith("/x/true") and any(
                n.startswith("Scalars:") for n in ch.to_record_batch().schema.names):
            rows[ch.entity_path] = rows.get(ch.entity_path, 0) + ch.num_rows
    for (traj, ctrl), r in runs.items():
        n = int(round(r["duration_s"] / 0.005)) + 1
        if ctrl in ctrls:
            assert rows[f"/{traj}/{ctrl}/x/true"] == n, (traj, ctrl)
        else:  # the same run as rm's: recorded once
            assert f"/{traj}/{ctrl}/x/true" not in rows


def test_reproduce_refuses_a_file_as_output_folder(tmp_path):
    target = tmp_path / "file.txt"
    target.write_text("x")
    out = microlathe("reproduce", "--quick", "--out", str(target), check=False)
    assert out.returncode == 2 and "--out" in out.stderr and "Traceback" not in out.stderr


@pytest.mark.slow
@pytest.mark.cli
def test_ctrl_c_while_reproduce_starts_its_workers_prints_one_line(tmp_path):
    """SIGINT to the process group 4 s in (the worker processes are importing, or starting
    their first runs): one line, exit 130, no worker's traceback."""
    import os
    import signal
    import subprocess
    import time

    from helpers import cli_command, cli_env

    # a shell running the suite in the background may have set SIGINT to "ignored", which
    # children inherit (and Python then keeps): give reproduce the default Ctrl-C, as in a
    # terminal (as tests/test_study.py does)
    p = subprocess.Popen(cli_command("reproduce", "--quick", "--out", tmp_path / "r",
                                     "--no-progress"), stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True, env=cli_env(),
                         start_new_session=True,
                         preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    time.sleep(4.0)
    os.killpg(p.pid, signal.SIGINT)
    _, err = p.communicate(timeout=120)
    assert p.returncode == 130 and err == "microlathe reproduce: interrupted\n", err


def _study(folder, controller="pi", rows=((0.0, 0.2, 0.02), (0.25, 0.2, 0.31), (0.5, 0.2, -0.5),
                                          (0.25, 0.4, 0.19))):
    folder.mkdir()
    (folder / "spec.toml").write_text(
        f'method = "grid"\ntrajectory = "step"\ncontroller = "{controller}"\nduration_s = 1.5\n'
        'metrics = ["steady_state_error_um"]\n[parameters]\n"pi.dead_zone_um" = [0.0, 0.5]\n'
        '"pi.kp" = [0.1, 0.7]\n')
    lines = ["sample,pi.dead_zone_um,pi.kp,steady_state_error_um,status,error"]
    lines += [f"{i},{dz},{kp},{e},ok," for i, (dz, kp, e) in enumerate(rows)]
    lines.append(f"{len(rows)},0.1,0.1,,failed,diverged")
    (folder / "results.csv").write_text("\n".join(lines) + "\n")
    (folder / "summary.json").write_text('{"spec": "studies/pi_dead_zone.toml"}')
    return folder


def test_a_pi_study_shows_where_the_papers_pi_figure_falls(tmp_path):
    """``--pi-study``: the cells within a factor 1.5 of the paper's 0.3 um (0.2 to 0.45 um in
    magnitude): of the four ok rows only 0.31 (0.19 is below 0.2, 0.5 above 0.45, 0.02 far
    below); the failed sample is left out. 0.25 um is 4 counts of 62.5 nm."""
    from microlathe_sim.experiments.reproduce import read_pi_study
    from microlathe_sim.output.report import pi_study_matches, pi_study_section

    st = read_pi_study(_study(tmp_path / "s"))
    assert st["name"] == "pi_dead_zone" and len(st["rows"]) == 4
    metric, target, hits = pi_study_matches(st)
    assert (metric, target) == ("steady_state_error_um", 0.3)
    assert [(h["pi.dead_zone_um"], h["pi.kp"]) for h in hits] == [(0.25, 0.2)]
    text = "\n".join(pi_study_section({"pi_studies": [st], "machine": {}}))
    assert "1 of 4 cells: 4 counts, kp 0.2" in text


def test_a_pi_study_of_another_controller_is_refused_before_any_work(tmp_path):
    from helpers import microlathe

    out = microlathe("reproduce", "--pi-study", _study(tmp_path / "rm", controller="rm"),
                     "--out", tmp_path / "o", check=False)
    assert out.returncode == 2
    assert out.stderr.strip().count("\n") == 0 and "a study of pi over" in out.stderr
    assert not (tmp_path / "o").exists()
