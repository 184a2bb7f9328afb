"""The recordings' views read back with rerun's own reader: the circle's radial-error scale, the
3D view's true kinematics and magnified tool-tip error, the program view in the program's own
coordinates with its DRO."""

import re

import mujoco
import numpy as np
import pytest
from test_recording import column, layout, read

from microlathe_sim.experiments.closed_loop import run_program, run_trajectory
from microlathe_sim.experiments.trajectories import CIRCLE_CENTRE_UM, CIRCLE_RADIUS_UM
from microlathe_sim.output.recording import RecordedRun, write_recording


def _strips(chunks, entity):
    """The strips of a static LineStrips2D/3D entity, as float arrays."""
    (rows,) = [r for r in (column(chunks, entity, "LineStrips2D:strips")
                           or [column(chunks, entity, "LineStrips3D:strips")]) if r]
    return [np.array(s, dtype=float) for s in rows]


@pytest.fixture(scope="module")
def circle_runs(machine):
    """PI and RM on the circle, 0.6 s: RM's chatter (about +/-1 um) has set in by then."""
    return {c: run_trajectory("circle", c, machine=machine, duration_s=0.6).result
            for c in ("pi", "rm")}


@pytest.fixture(scope="module")
def circle_rrd(tmp_path_factory, machine, circle_runs):
    path = tmp_path_factory.mktemp("views") / "circle.rrd"
    write_recording(path, [RecordedRun(f"/circle/{c}", machine, r, circle=True, controller=c)
                           for c, r in circle_runs.items()])
    return path


def _radial_error(res):
    """The oracle: distance from the circle's centre minus the radius, from the true x, z."""
    x, z = res.axes["x"].true_um, res.axes["z"].true_um
    return np.hypot(x - CIRCLE_CENTRE_UM["x"], z - CIRCLE_CENTRE_UM["z"]) - CIRCLE_RADIUS_UM


def test_circle_gain_keeps_the_largest_error_within_a_third_of_the_radius(circle_rrd,
                                                                          circle_runs):
    chunks, _ = read(circle_rrd)
    r0 = CIRCLE_RADIUS_UM
    peak = max(np.max(np.abs(_radial_error(r))) for r in circle_runs.values())
    assert peak > 1.0  # RM's chatter: at the old fixed x20 it would reach past the centre
    gains = set()
    for c, res in circle_runs.items():
        text = column(chunks, f"/circle/{c}/circle/scale", "TextDocument:text")[0]
        text = text[0] if isinstance(text, list) else text
        k = float(re.search(r"gain: ([\d.]+)", text).group(1))
        gains.add(k)
        (trace,) = _strips(chunks, f"/circle/{c}/circle/radial_error")
        # drawn with z negated (rerun's y points down): back to (x, z)
        drawn = np.hypot(trace[:, 0] - CIRCLE_CENTRE_UM["x"],
                         -trace[:, 1] - CIRCLE_CENTRE_UM["z"]) - r0
        # the band's outline is the radial error magnified k times (float32 coordinates of
        # about 40 um: 5e-6 um resolution, over k)
        np.testing.assert_allclose(drawn / k, _radial_error(res), atol=1e-4 / k + 1e-5)
        assert np.max(np.abs(drawn)) <= 0.3 * r0 + 1e-4
        # guide rings at R +/- k x 0.5 and 1 um, where they fit within R/2
        rings = sorted(np.hypot(s[0, 0] - CIRCLE_CENTRE_UM["x"],
                                -s[0, 1] - CIRCLE_CENTRE_UM["z"])
                       for s in _strips(chunks, f"/circle/{c}/circle/guide_rings"))
        want = sorted(r0 + sgn * k * e for e in (0.5, 1.0) if k * e <= r0 / 2
                      for sgn in (1, -1))
        np.testing.assert_allclose(rings, want, atol=1e-4)
    (k,) = gains  # one scale for every controller of the tab
    # the largest 1-2-5 factor that keeps the peak within 0.3 R: the next one up would not
    nxt = {1: 2, 2: 5, 5: 10}[int(round(k / 10 ** np.floor(np.log10(k))))] * \
        10 ** np.floor(np.log10(k))
    assert k * peak <= 0.3 * r0 < nxt * peak
    # one small view per controller, with the same bounds, named with the gain
    views = [v for v in layout(circle_rrd) if v["kind"] == "2D"]
    assert len(views) == 2 and all(f"radial error x{k:g}" in v["name"] for v in views)
    assert {"PI", "RM eq. 12"} == {v["name"].split(": ")[1].rsplit(" circle", 1)[0]
                                   for v in views}


def test_circle_views_share_their_bounds(circle_rrd):
    from rerun.chunk import RrdReader

    reader = RrdReader(str(circle_rrd))
    ranges = []
    for entry in reader.blueprints():
        for ch in reader.store(store=entry).stream():
            rb = ch.to_record_batch()
            for name in rb.schema.names:
                if name.startswith("VisualBounds2D:"):
                    ranges.append(rb.column(name).to_pylist()[0])
    assert len(ranges) == 2 and ranges[0] == ranges[1]
    box = ranges[0][0] if isinstance(ranges[0], list) else ranges[0]
    # the bounds hold the circle and its rings (R + 0.5 R) about the centre
    (x0, x1), (y0, y1) = box["x_range"], box["y_range"]
    cx, cz, r0 = CIRCLE_CENTRE_UM["x"], CIRCLE_CENTRE_UM["z"], CIRCLE_RADIUS_UM
    assert x0 < cx - 1.5 * r0 and x1 > cx + 1.5 * r0
    assert y0 < -cz - 1.5 * r0 and y1 > -cz + 1.5 * r0


def test_3d_lathe_moves_at_one_to_one_and_the_tool_tip_shows_the_magnified_error(
        circle_rrd, circle_runs, machine):
    chunks, _ = read(circle_rrd)
    res = circle_runs["rm"]
    m = machine.model
    # the slides at 1:1: x_main's world translation minus its start is the true x [m]
    pos = np.array(column(chunks, "/circle/rm/scene/x_main",
                          "Transform3D:translation")).reshape(-1, 3)
    np.testing.assert_allclose(pos[:, 0] - m.body("x_main").pos[0],
                               res.axes["x"].true_um * 1e-6, atol=1e-9)
    # the tool tip, from the MJCF: the diamond's face towards the work, in z_main's frame
    d = mujoco.MjData(m)
    mujoco.mj_kinematics(m, d)
    g = m.geom("diamond_tool").id
    tip0 = d.geom_xpos[g] - np.array([m.geom_size[g][0], 0, 0]) - d.xpos[m.body("z_main").id]
    x, z = res.axes["x"], res.axes["z"]
    # the work moves (slide x along world X, z along world Y); the tool stands: the tip
    # relative to the work is tip0 minus the slides' displacement
    commanded = tip0 - 1e-6 * np.c_[x.reference_um, z.reference_um, 0 * x.reference_um]
    true = tip0 - 1e-6 * np.c_[x.true_um, z.true_um, 0 * x.true_um]
    name = next(v["name"] for v in layout(circle_rrd) if v["name"].startswith("circle: lathe"))
    k = float(re.search(r"tool-tip error x([\d.]+)", name).group(1))
    assert k >= 10
    shown = np.array(column(chunks, "/circle/rm/scene/z_main/tool_tip",
                            "Points3D:positions")).reshape(-1, 3)
    # displaced from its true pose by the magnified error, not by the magnified motion
    # (float32 positions of about 20 mm: 2e-9 m)
    np.testing.assert_allclose(shown - commanded, k * (true - commanded), atol=5e-9)
    motion = np.linalg.norm(true - true[0], axis=1).max()
    assert np.linalg.norm(shown - true, axis=1).max() < 0.5 * k * motion


PROGRAM = """G18 G21 G90 G94 G8
M3 S12000
G0 X0.995 Z0.02
G1 Z-0.03 F12
G7
G0 X2.05
M30
"""


@pytest.fixture(scope="module")
def program_rrd(tmp_path_factory, machine):
    folder = tmp_path_factory.mktemp("program")
    src = folder / "p.ngc"
    src.write_text(PROGRAM)
    ex = run_program(src, "pi", machine=machine, tail_s=0.1)
    path = write_recording(folder / "p.rrd", [RecordedRun(
        "/run", ex.machine, ex.result, program=ex.program, motion=ex.motion, controller="pi",
        error_percentile=95.0)])
    return path, ex


def test_program_view_speaks_the_programs_coordinates(program_rrd):
    path, ex = program_rrd
    chunks, _ = read(path)
    # (Z, X) in mm: the G0 X0.995 Z0.02 ends at Z 0.02, X 0.995 (not at the slide's +10 um)
    rapids = _strips(chunks, "/run/program/rapids")
    feeds = _strips(chunks, "/run/program/feeds")
    ends = np.vstack([r[-1] for r in rapids])
    assert np.any(np.all(np.abs(ends - [0.02, 0.995]) < 1e-6, axis=1))
    (feed,) = feeds  # G1 Z-0.03: the one feed, at X 0.995 from Z 0.02 to -0.03
    np.testing.assert_allclose(feed[:, 1], 0.995, atol=1e-6)
    np.testing.assert_allclose(feed[[0, -1], 0], [0.02, -0.03], atol=1e-6)
    # under G7 X is a diameter: G0 X2.05 reads 2.05
    assert np.any(np.abs(ends[:, 1] - 2.05) < 1e-6)
    # rapids dashed: no dash is longer than the feed
    assert len(rapids) > 3
    # the DRO, one text per servo tick: X and Z of the true position, F and the line
    dro = column(chunks, "/run/program/dro", "TextDocument:text")
    dro = [t[0] if isinstance(t, list) else t for t in dro]
    assert len(dro) == ex.result.time_s.size
    x_um, z_um = ex.result.axes["x"].true_um, ex.result.axes["z"].true_um
    z_ref = 0.100 - ex.result.axes["z"].reference_um / 1000  # program Z of the reference
    k = int(np.flatnonzero(z_ref < -0.01)[0])  # on the feed of line 4
    assert "line 4: G1 Z-0.03 F12" in dro[k] and "F 12.0 mm/min" in dro[k]
    # the oracle: the start pose is X 1.005 (radius), Z 0.1 (model/README.md); the slides
    # move the work, so program = start minus slide displacement
    x_dro = float(re.search(r"X\s+(-?[\d.]+) mm", dro[k]).group(1))
    z_dro = float(re.search(r"Z\s+(-?[\d.]+) mm", dro[k]).group(1))
    assert x_dro == pytest.approx(1.005 - x_um[k] / 1000, abs=6e-5)  # printed to 0.1 um
    assert z_dro == pytest.approx(0.100 - z_um[k] / 1000, abs=6e-5)
    last = dro[-1]
    assert "diameter, G7" in last and float(re.search(r"X\s+([\d.]+)", last).group(1)) == \
        pytest.approx(2 * (1.005 - x_um[-1] / 1000), abs=1e-4)
    views = {v["name"]: v for v in layout(path)}
    assert any(n.startswith("run: DRO") for n in views)
    assert any("Z+ right" in n and "rapids dashed" in n for n in views)
    assert any("scaled from cutting moves only" in n for n in views)


def test_circle_png_shares_its_axes_and_one_radial_error_scale(tmp_path, circle_runs):
    import matplotlib

    matplotlib.use("Agg")
    from types import SimpleNamespace

    import matplotlib.pyplot as plt

    from microlathe_sim.output import figures

    captured = {}
    real_close = plt.close
    plt.close = lambda fig=None: captured.setdefault("fig", fig)  # keep the figure to read
    try:
        figures.circle_figure({"design": {"rm": {"omega_n_best": 320.0}}},
                              {("circle", c): SimpleNamespace(result=r)
                               for c, r in circle_runs.items()}, tmp_path / "circle.png")
    finally:
        plt.close = real_close
    fig = captured["fig"]
    assert (tmp_path / "circle.png").stat().st_size > 10_000
    top = [a for a in fig.axes if a.get_aspect() == 1.0]
    assert len(top) == 2
    assert top[0].get_xlim() == top[1].get_xlim() and top[0].get_ylim() == top[1].get_ylim()
    low = [a for a in fig.axes if a not in top]
    assert low[0].get_ylim() == low[1].get_ylim()  # the radial errors on one axis
    ks = set()
    r0 = CIRCLE_RADIUS_UM
    for ax, res in zip(top, circle_runs.values(), strict=True):
        (line,) = [ln for ln in ax.get_lines() if ln.get_label().startswith("radial error x")]
        k = float(line.get_label().rsplit("x", 1)[1])
        ks.add(k)
        drawn = np.hypot(line.get_xdata() - CIRCLE_CENTRE_UM["x"],
                         line.get_ydata() - CIRCLE_CENTRE_UM["z"]) - r0
        np.testing.assert_allclose(drawn / k, _radial_error(res), atol=1e-9)
        assert np.max(np.abs(drawn)) <= 0.3 * r0 + 1e-9
    assert len(ks) == 1 and f"radial error x{ks.pop():g}" in fig._suptitle.get_text()
    real_close(fig)


# Sharma, Wu and Dalal (2005), Table 1: L*a*b* pairs and their CIEDE2000 distance (the
# reference implementation's test data, 4 decimals)
SHARMA = [((50.0, 2.6772, -79.7751), (50.0, 0.0, -82.7485), 2.0425),
          ((50.0, 0.0, 0.0), (50.0, -1.0, 2.0), 2.3669),
          ((50.0, 2.5, 0.0), (73.0, 25.0, -18.0), 27.1492),
          ((50.0, 2.5, 0.0), (61.0, -5.0, 29.0), 22.8977),
          ((50.0, 2.5, 0.0), (56.0, -27.0, -3.0), 31.9030),
          ((50.0, 2.5, 0.0), (58.0, 24.0, 15.0), 19.4535)]


def test_ciede2000_reproduces_sharmas_test_data():
    from microlathe_sim.output.palette import ciede2000

    for a, b, want in SHARMA:
        assert ciede2000(a, b) == pytest.approx(want, abs=6e-5)  # the table's 4 decimals
        assert ciede2000(b, a) == pytest.approx(want, abs=6e-5)


def test_srgb_to_lab_meets_the_standards_anchor_points():
    from microlathe_sim.output.palette import lab

    # white is L* 100 with no chroma (D65); sRGB red is L* 53.24, a* 80.09, b* 67.20 (the
    # sRGB primaries in CIELAB, to 0.01)
    assert lab("#ffffff") == pytest.approx((100.0, 0.0, 0.0), abs=1e-3)
    assert lab("#ff0000") == pytest.approx((53.24, 80.09, 67.20), abs=0.01)


def test_no_two_controllers_share_a_colour_by_a_perceptual_distance():
    from microlathe_sim import controller_spec
    from microlathe_sim.output import palette

    d, a, b = palette.closest_pair()
    assert d >= palette.MIN_DISTANCE_DE2000, (a, b, d)
    assert set(controller_spec.NAMES) <= set(palette.CONTROLLER_COLORS)
    # the check sees a near-duplicate: the registry's two pinks (RM+ILC, RM+HC)
    near = palette.closest_pair({"rm_ilc": "#e377c2", "rm_hc": "#e7969c", "pi": "#1f77b4"})
    assert near[0] < palette.MIN_DISTANCE_DE2000


def test_compare_png_draws_the_papers_lines(tmp_path, monkeypatch):
    import matplotlib.pyplot as plt

    from microlathe_sim.experiments.reproduce import PAPER
    from microlathe_sim.output import compare

    names = ["linear max after 0.1 s [um]", "step steady-state [um]", "circle RMS radial [um]"]
    result = {"controllers": ["pi", "rm", "pi_ilc"],
              "figures": {"pi": dict(zip(names, (0.8, 0.2, 0.1), strict=True)),
                          "rm": dict(zip(names, (1.5, 0.0, 0.3), strict=True)),
                          "pi_ilc": dict(zip(names, (None, None, 0.05), strict=True))}}
    kept = {}
    monkeypatch.setattr(plt, "close", lambda fig=None: kept.setdefault("fig", fig))
    compare.figure(result, tmp_path / "compare.png")
    axes = {a.get_title(): a for a in kept["fig"].axes}
    lines = {ln.get_label(): ln.get_ydata()[0] for ln in axes["linear max after 0.1 s"].lines}
    assert lines["paper: PI 0.9 um"] == PAPER["linear"]["pi_max_error_um"]
    assert lines["paper: RM below 0.5 um (target)"] == PAPER["linear"]["rm_max_error_um_below"]
    step = {t.get_text() for t in axes["step steady-state"].texts}
    assert {"0", "n/a"} <= step  # RM's zero marked, PI+ILC's missing run said
    assert not [ln for ln in axes["circle RMS radial"].lines if ln.get_label().startswith("paper")]


def _images(text):
    return re.findall(r"!\[[^\]]*\]\(([^)\s]+)\)", text)


def test_report_places_each_figure_under_its_claim():
    import json
    from pathlib import Path

    from microlathe_sim.output import report

    folder = Path(__file__).resolve().parents[1] / "docs" / "results" / "reproduce"
    summary = json.loads((folder / "summary.json").read_text())
    text = report.render(summary)
    named = _images(text)
    assert set(named) == set(summary["figures"]) and len(named) == len(set(named))
    assert all((folder / n).exists() for n in named)
    at = {n: text.index(f"]({n})") for n in named}
    heads = {h: text.index(h) for h in ("## Identified plant", "## Controllers designed",
                                        "## Results beside the paper", "## Discussion")}
    # the identification under the plant's table, the scan under the design, the four tests'
    # figures under the results table: all before the discussion, none in a list at the end
    plant, design = heads["## Identified plant"], heads["## Controllers designed"]
    assert plant < at["identification.png"] < design
    assert design < at["scan.png"] < heads["## Results beside the paper"]
    for n in ("linear.png", "sine.png", "step.png", "circle.png"):
        assert heads["## Results beside the paper"] < at[n] < heads["## Discussion"]
    assert "## Figures" not in text and "## Other figures" not in text


def test_machining_report_shows_each_cuts_figures_and_an_undefined_rz_as_undefined():
    import json
    from pathlib import Path

    from microlathe_sim.output import machining

    d = Path(__file__).resolve().parents[1] / "docs" / "results" / "machining"
    r = json.loads((d / "machining.json").read_text())
    names = [*r["controllers"], *(f"sources/{n}" for n in r["error_sources"])]
    figures = {n: n for n in names} | {machining.OVERLAY: machining.OVERLAY}
    text = machining.compare_report(r["controllers"], r["program"], sources=r["error_sources"],
                                    controller=r["controller"], figures=figures)
    named = _images(text)
    for n in names:
        assert f"{n}/profile.png" in named and f"{n}/roundness.png" in named
    # inline: the sources' figures under the sources' table, the controllers' under theirs
    ctrl_head = text.index("## Controllers")
    assert text.index("](sources/none/profile.png)") < ctrl_head
    assert text.index(f"]({machining.OVERLAY})") < ctrl_head
    assert text.index(f"]({next(iter(r['controllers']))}/profile.png)") > ctrl_head
    # an Rz from no whole sampling length: undefined, with the reason, never a number
    short = {c: {**m, "sampling_lengths": 0} for c, m in r["controllers"].items()}
    text = machining.compare_report(short, r["program"], controller=r["controller"])
    row = next(ln for ln in text.splitlines() if ln.startswith("| Rz [um]"))
    assert row.count(machining.UNDEFINED_RZ) == len(short)
    assert not re.search(r"\| \d+\.\d{4} ", row)  # no measured cell (the paper's 1.5 stays)
    assert f"Rz {machining.UNDEFINED_RZ.split(':')[0]}" in text


def test_the_skin_shows_the_texture_not_the_runout():
    from microlathe_sim.output.views import skin_range_um, surface_residual_um

    theta = np.linspace(0, 2 * np.pi, 90, endpoint=False)
    a = np.linspace(0, 300, 120)
    feed = 0.1 * np.sin(2 * np.pi * a / 5.0)  # 0.2 um peak to valley feed marks, 5 um feed
    runout = 2.5 * np.cos(theta - 0.7)  # a 2.5 um eccentricity: the spindle, not the surface
    diameter = -0.8  # 0.8 um under size
    dev = runout[:, None] + feed[None, :] + diameter
    texture = surface_residual_um(dev, theta)
    # the construction's own texture comes back (exact: the runout is the sections' circle
    # offset, the diameter the mean; the marks' mean over the length, removed with it)
    np.testing.assert_allclose(texture, np.broadcast_to(feed - feed.mean(), dev.shape),
                               atol=1e-12)
    # the colours span the texture: half of Rz, here the marks' 0.2 um, not the 5 um runout
    assert skin_range_um(texture, 0.2) == pytest.approx(0.1)
    assert skin_range_um(texture, None) == pytest.approx(0.1, rel=0.02)


def test_identification_figure_has_a_residual_panel_that_sees_a_misfit(tmp_path, monkeypatch):
    import matplotlib.pyplot as plt

    from microlathe_sim.output.figures import free_run_um, identification_figure

    rng = np.random.default_rng(5)
    u = np.repeat(rng.choice([-0.3, 0.3], 40), 5)
    t = 0.005 * np.arange(u.size)
    a1, a2 = 6.67e-6, 0.0033
    exact = free_run_um(a1, a2, u, 3.0)  # the model's own response: nothing left to explain
    bumped = exact.copy()
    bumped[100:] += 0.2  # a 0.2 um slip the model cannot make

    def residual(y):
        kept = {}
        monkeypatch.setattr(plt, "close", lambda fig=None: kept.setdefault("fig", fig))
        identification_figure({}, {"x": {"_time_s": t, "_command": u, "_measured_um": y,
                                         "alpha1": a1, "alpha2": a2, "fit_ratio": 0.96}},
                              tmp_path / "i.png")
        axes = kept["fig"].axes
        assert len(axes) == 4  # command, position, motion, residual
        (line,) = [ln for ln in axes[3].lines if ln.get_label().startswith("residual")]
        plt.close(kept["fig"])
        return np.asarray(line.get_ydata())

    assert np.max(np.abs(residual(exact))) < 1e-9 * np.ptp(exact)
    assert np.max(np.abs(residual(bumped))) == pytest.approx(0.2, rel=1e-6)


def _kept_figure(monkeypatch):
    import matplotlib.pyplot as plt

    kept = {}
    monkeypatch.setattr(plt, "close", lambda fig=None: kept.setdefault("fig", fig))
    return kept


def test_morris_plot_says_no_effect_instead_of_names_at_the_origin(tmp_path, monkeypatch):
    from types import SimpleNamespace

    from microlathe_sim.study.plots import plot_indices

    spec = SimpleNamespace(method="morris", metrics=["tracking_max_abs_error_um"],
                           trajectory="linear", controller="pi", path="s.toml")
    indices = [{"metric": "tracking_max_abs_error_um", "parameter": p, "mu_star": mu,
                "sigma": sd} for p, mu, sd in (("guide.friction", 0.4, 0.1),
                                               ("clamp.force_n", 0.0, 0.0),
                                               ("encoder.noise_um", 0.0, 0.0))]
    kept = _kept_figure(monkeypatch)
    plot_indices(tmp_path / "indices.png", indices, spec)
    (ax,) = kept["fig"].axes
    texts = [t.get_text() for t in ax.texts]
    assert any(t.startswith("no effect") and "clamp.force_n" in t and "encoder.noise_um" in t
               for t in texts)
    annotated = [t.get_text() for t in ax.texts if t.get_text() in ("clamp.force_n",
                                                                   "guide.friction")]
    assert annotated == ["guide.friction"]  # no name printed at (0, 0)
    assert ax.get_title().startswith("largest following error after 0.1 s [um]")


def test_grid_plot_draws_seeds_as_error_bars_and_a_labelled_stability_line(tmp_path,
                                                                          monkeypatch):
    from types import SimpleNamespace

    from microlathe_sim.output import palette
    from microlathe_sim.study.plots import plot_grid

    spec = SimpleNamespace(method="grid", metrics=["rm_max_pole_magnitude"], trajectory="step",
                           controller="rm", path="g.toml", names=["rm.omega_n", "servo.seed"],
                           parameters={"rm.omega_n": [200.0, 320.0], "servo.seed": [1.0]})
    rows = [{"rm.omega_n": w, "servo.seed": 1.0} for w in (200.0, 200.0, 320.0, 320.0)]
    results = {i: {"status": "ok", "rm_max_pole_magnitude": v}
               for i, v in enumerate((0.8, 0.9, 1.1, 1.3))}
    kept = _kept_figure(monkeypatch)
    plot_grid(tmp_path / "grid.png", spec, rows, results)
    (ax,) = kept["fig"].axes
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert any("mean, min-max of 2 seeds" in lab for lab in labels)
    assert any(lab.startswith("|z| = 1") for lab in labels)
    (bars,) = ax.containers  # the error bars: from each cell's lowest to its highest
    line = bars.lines[0]
    np.testing.assert_allclose(line.get_ydata(), [0.85, 1.2])
    seg = np.array([s[:, 1] for s in bars.lines[2][0].get_segments()])
    np.testing.assert_allclose(seg, [[0.8, 0.9], [1.1, 1.3]])
    assert line.get_color() == palette.color("rm")


def test_events_are_marked_where_they_happen(circle_rrd, circle_runs):
    chunks, _ = read(circle_rrd)
    res = circle_runs["rm"]
    # saturation onsets: the first tick of each run of |u| at the limit (RM's bang-bang)
    lim = res.meta["command_limit"]
    sat = np.abs(res.axes["x"].command) >= lim - 1e-9
    want = np.flatnonzero(sat & ~np.r_[False, sat[:-1]])
    assert want.size > 3
    ticks = column(chunks, "/circle/rm/x/events/saturation", "servo_tick")
    assert ticks == want.tolist()
    # the reference's reversal: x = R sin(2 pi t / 2 s) turns at t = 0.5 s
    (t,) = [v.total_seconds() for v in column(chunks, "/circle/rm/x/events/reversal",
                                              "sim_time")]
    assert t == pytest.approx(0.5, abs=0.0051)  # within one servo period


def test_error_figures_draw_the_papers_lines(tmp_path, monkeypatch, circle_runs):
    from types import SimpleNamespace

    from microlathe_sim.experiments.reproduce import PAPER
    from microlathe_sim.output import figures

    kept = _kept_figure(monkeypatch)
    ex = {("linear", c): SimpleNamespace(result=r, axes=("x",)) for c, r in circle_runs.items()}
    figures.trajectory_figure({"design": {"rm": {"omega_n_best": 320.0}}}, ex, "linear",
                              tmp_path / "linear.png")
    errs = [a for a in kept["fig"].axes if a.get_ylabel() == "error [um]"]
    assert len(errs) == 2
    for ax in errs:
        ys = sorted({ln.get_ydata()[0] for ln in ax.lines if ln.get_linestyle() in ("--", ":")})
        pi, rm = PAPER["linear"]["pi_max_error_um"], PAPER["linear"]["rm_max_error_um_below"]
        assert ys == sorted([pi, -pi, rm, -rm])


def test_the_runs_figures_text_agrees_with_the_metrics(machine):
    from microlathe_sim.output.recording import figures_text

    ex = run_trajectory("step", "pi", machine=machine, duration_s=0.8)
    text = figures_text([RecordedRun("/run", machine, ex.result, controller="pi",
                                     error_from_s=0.4)])
    row = next(ln for ln in text.splitlines() if ln.startswith("| PI | x |"))
    cells = [c.strip() for c in row.strip("|").split("|")]
    m = ex.metrics["axes"]["x"]  # the oracle: the experiments' own metrics of the run
    e, t = ex.result.axes["x"].error_um, ex.result.time_s
    assert float(cells[2]) == pytest.approx(np.max(np.abs(e[t >= 0.4])), abs=5e-4)  # 3 dp
    assert float(cells[3]) == pytest.approx(m["rms_error_um"], abs=5e-4)
    assert float(cells[5]) == pytest.approx(m["overshoot_um"], abs=5e-4)
