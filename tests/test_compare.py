"""``microlathe compare``: every controller on the four tests, its table from its own runs."""

import json
import re

from helpers import microlathe, strict_loads


def test_compare_writes_a_table_that_equals_its_runs(tmp_path):
    out = microlathe("compare", "--controllers", "pi,pi_ilc", "--periods", "1", "--out",
                     tmp_path / "c", "--workers", "2", "--no-progress", "--json", timeout=600)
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


def test_compare_refuses_an_unknown_controller_and_controller_settings(tmp_path):
    bad = microlathe("compare", "--controllers", "pi,pid", "--out", tmp_path / "x", check=False)
    assert bad.returncode == 2 and "unknown controller 'pid'" in bad.stderr
    assert len(bad.stderr.strip().splitlines()) == 1
    knob = microlathe("compare", "--set", "pi.kp=1", "--out", tmp_path / "y", check=False)
    assert knob.returncode == 2 and "each controller with its defaults" in knob.stderr
