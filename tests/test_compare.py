"""``microlathe compare``: every controller on the four tests, its table from its own runs."""

import json
import re

import numpy as np
import pytest
from helpers import microlathe, strict_loads


@pytest.mark.slow
def test_compare_writes_a_table_that_equals_its_runs(tmp_path):
    # the fast preset (rigid contacts, 10 us): the table and the recording are the runs'
    # whatever the physics
    out = microlathe("compare", "--controllers", "pi,pi_ilc", "--periods", "1", "--out",
                     tmp_path / "c", "--workers", "2", "--no-progress", "--json",
                     "--rrd", tmp_path / "c.rrd", "--set", "sim.preset=fast", timeout=600)
    result = strict_loads(out.stdout)
    saved = json.loads((tmp_path / "c" / "compare.json").read_text())
    assert saved["figures"] == result["figures"]
    runs = result["runs"]
    # learning needs a periodic reference: no linear or step run for pi_ilc
    assert set(runs["linear"]) == {"pi"} and set(runs["sine"]) == {"pi", "pi_ilc"}
    assert result["figures"]["pi_ilc"]["linear max after 0.1 s [um]"] is None
    # every figure is its run's own metric
    assert result["figures"]["pi"]["sine last-period RMS [um]"] == \
        runs["sine"]["pi"]["axes"]["x"]["last_period_rms_error_um"]
    assert result["figures"]["pi"]["circle last-period max radial [um]"] == \
        runs["circle"]["pi"]["last_period_radial_error_max_um"]
    # one period each: 200 samples of the sine, 400 of the circle (+1)
    assert result["durations_s"] == {"linear": 2.5, "step": 1.5, "sine": 1.0, "circle": 2.0}
    md = (tmp_path / "c" / "COMPARE.md").read_text()
    row = next(line for line in md.splitlines() if line.startswith("| PI+ILC (`pi_ilc`)"))
    cells = [c.strip() for c in row.strip("|").split("|")][1:]
    assert cells[:4] == ["n/a"] * 4
    assert cells[4] == f"{result['figures']['pi_ilc']['sine last-period RMS [um]']:.3f}"
    assert (tmp_path / "c" / "compare.png").stat().st_size > 0
    assert re.search(r"1 periods? of the sine", md)
    # --rrd: every run recorded under /<test>/<controller>, each circle in a view of its own
    # at identical bounds; the recorded errors are the runs' (their metric, computed apart)
    from test_recording import _flat, column, read

    chunks, views = read(tmp_path / "c.rrd")
    prefixes = {"/".join(str(e).split("/")[:3]) for e in chunks}
    assert {"/linear/pi", "/step/pi", "/sine/pi", "/sine/pi_ilc", "/circle/pi",
            "/circle/pi_ilc"} <= prefixes and "/linear/pi_ilc" not in prefixes
    error = _flat(column(chunks, "/linear/pi/x/error", "Scalars:scalars"))
    assert np.max(np.abs(error)) == pytest.approx(
        runs["linear"]["pi"]["axes"]["x"]["max_abs_error_um"], rel=1e-9)
    circles = [v for v in views if v[0] == "2D" and "circle" in (v[1] or "")]
    assert len(circles) == 2, views


def test_compare_refuses_an_unknown_controller_and_controller_settings(tmp_path):
    bad = microlathe("compare", "--controllers", "pi,pid", "--out", tmp_path / "x", check=False)
    assert bad.returncode == 2 and "unknown controller 'pid'" in bad.stderr
    assert len(bad.stderr.strip().splitlines()) == 1
    knob = microlathe("compare", "--set", "pi.kp=1", "--out", tmp_path / "y", check=False)
    assert knob.returncode == 2 and "each controller with its defaults" in knob.stderr


@pytest.mark.slow
def test_robustness_reports_the_worst_of_its_studys_own_results(tmp_path, machine, monkeypatch):
    """Two parameters, two levels each (5 samples, to keep it short): the worst case is the
    largest figure in the study's results.csv (read here with the csv module), the nominal is
    compare's own figure, the worst-at names the one parameter the sample moved, and the spec
    it wrote is one `microlathe study` accepts."""
    import csv

    from microlathe_sim.output.compare import render
    from microlathe_sim.study import load_spec
    from microlathe_sim.study import robustness as rob

    monkeypatch.setattr(rob, "ROBUSTNESS_RANGES", {"guide.friction": (0.15, 0.35),
                                                   "encoder.noise_um": (0.0, 0.02)})
    monkeypatch.setattr(rob, "ROBUSTNESS_LEVELS", 2)
    nominal = 1.234
    result = {"controllers": ["pi"], "periods": 1,
              "runs": {"linear": {"pi": {"axes": {"x": {"tracking_max_abs_error_um": nominal}}}}},
              "figures": {"pi": {"linear max after 0.1 s [um]": nominal}},
              "durations_s": {"sine": 1.0, "circle": 2.0}}
    (tmp_path / "pi").mkdir()
    (tmp_path / "pi" / "results.csv").write_text("stale\n")  # compare's own earlier output
    # the fast preset in every sample: the worst case is its results' whatever the physics
    out = rob.robustness(machine, result, tmp_path, workers=2, progress=False,
                         settings={"sim.preset": "fast"})["pi"]
    with open(tmp_path / "pi" / "results.csv", newline="") as f:
        rows = [r for r in csv.DictReader(f) if r["status"] == "ok"]
    by_sample = {int(r["sample"]): r for r in rows}  # rows land in the order they finish
    figs = {k: float(r["tracking_max_abs_error_um"]) for k, r in by_sample.items()}
    assert len(figs) == 5 and out["samples"] == 5 and out["failed"] == 0
    worst = max(figs, key=figs.get)
    assert out["worst_um"] == figs[worst] and out["centre_um"] == figs[0]
    assert out["nominal_um"] == nominal
    assert out["worst_over_nominal"] == figs[worst] / nominal
    if worst:
        moved = [n for n in ("guide.friction", "encoder.noise_um")
                 if float(by_sample[worst][n]) != float(by_sample[0][n])]
        assert out["worst_at"].startswith(moved[0]) if moved else "noise seed" in out["worst_at"]
    spec = load_spec(tmp_path / "pi" / "spec.toml")
    assert spec.controller == "pi" and spec.method == "oat" and spec.trajectory == "linear"
    result["robustness"] = {"pi": out}
    assert f"| {figs[worst]:.3f} |" in render(result)
    # the text names the figure of the tests studied, only those
    assert "Figure: the linear test's maximum error after 0.1 s." in render(result)


def test_the_nominal_of_a_two_axis_figure_is_the_runs_own():
    """A cross-coupled controller's robustness figure is the circle's radial error, a figure
    of both axes that compare's run holds at its top level, not under an axis."""
    from microlathe_sim.study.robustness import nominal_figure, robustness_test

    test, metric, _ = robustness_test("ccc_pi", 10)
    assert (test, metric) == ("circle", "last_period_radial_error_max_um")
    result = {"runs": {"circle": {"ccc_pi": {metric: 0.372, "axes": {"x": {}, "z": {}}}},
                       "linear": {"pi": {"axes": {"x": {"tracking_max_abs_error_um": 2.4}}}}}}
    assert nominal_figure(result, "ccc_pi", test, metric) == 0.372
    assert nominal_figure(result, "pi", "linear", "tracking_max_abs_error_um") == 2.4
    assert nominal_figure(result, "rm", "linear", "tracking_max_abs_error_um") is None
