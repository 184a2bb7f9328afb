"""Rerun recordings, read back with rerun's own reader (rerun.chunk.RrdReader)."""

import os
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context

import numpy as np
import pytest
import rerun.chunk as rc
from helpers import microlathe

from microlathe_sim.experiments.closed_loop import run_trajectory
from microlathe_sim.output.recording import SERIES, RecordedRun, write_recording


def read(path):
    """{entity: [record batches]} of the recording store and the blueprint's view rows."""
    reader = rc.RrdReader(str(path))
    chunks = {}
    for ch in reader.store().stream():
        chunks.setdefault(ch.entity_path, []).append(ch.to_record_batch())
    views = []
    for entry in reader.blueprints():
        for ch in reader.store(store=entry).stream():
            rb = ch.to_record_batch()
            if "ViewBlueprint:class_identifier" in rb.schema.names:
                views.append(tuple(_scalar(rb.column(f"ViewBlueprint:{k}").to_pylist()[0])
                                   for k in ("class_identifier", "display_name",
                                             "space_origin")))
    return chunks, views


def _scalar(v):
    while isinstance(v, list):
        v = v[0]
    return v


def column(chunks, entity, name):
    """All values of a component column of ``entity`` (time-ordered, flattened per row)."""
    rows = []
    for rb in chunks[entity]:
        if name in rb.schema.names:
            rows.extend(rb.column(name).to_pylist())
    return rows


def _flat(rows):
    return np.array([r[0] if isinstance(r, list) else r for r in rows], dtype=float)


@pytest.fixture(scope="module")
def circle_run(machine):
    return run_trajectory("circle", "pi", machine=machine, duration_s=0.3,
                          config_overrides={"trace_window_s": (0.1, 0.12)})


def test_recording_holds_every_series_equal_to_the_result(tmp_path, machine, circle_run):
    res = circle_run.result
    path = write_recording(tmp_path / "c.rrd", [RecordedRun("/run", machine, res, circle=True,
                                                                 controller="pi")],
                           magnification=100.0)
    chunks, _ = read(path)
    n = res.time_s.size
    for axis in ("x", "z"):
        tr = res.axes[axis]
        expected = {"reference": tr.reference_um, "measured": tr.measured_um,
                    "true": tr.true_um, "error": tr.error_um, "command": tr.command}
        for key in SERIES:
            values = _flat(column(chunks, f"/run/{axis}/{key}", "Scalars:scalars"))
            assert values.size == n
            np.testing.assert_array_equal(values, expected[key])
        ticks = column(chunks, f"/run/{axis}/true", "servo_tick")
        assert ticks == list(range(n))
        times = column(chunks, f"/run/{axis}/true", "sim_time")
        np.testing.assert_allclose([t.total_seconds() for t in times], res.time_s, atol=1e-6)
    # physics-rate cycle window: 20 ms, one row per physics step (four whole cycles of the
    # trace window: the steps of 4 cycles, each phase's steps its stride long)
    steps = res.trace.time_s.size
    per_cycle = sum(round(0.00125 / res.timestep_s) // f for f in res.phase_strides)
    assert abs(steps - 4 * per_cycle) <= 2
    ext = _flat(column(chunks, "/run/cycle/x/extension_um", "Scalars:scalars"))
    np.testing.assert_array_equal(ext, res.trace.extension_um["x"])
    clamp = _flat(column(chunks, "/run/cycle/z/clamp_engaged", "Scalars:scalars"))
    np.testing.assert_array_equal(clamp, res.trace.clamp_engaged["z"].astype(float))
    assert len(column(chunks, "/run/cycle/phase", "Scalars:scalars")) == steps
    # the phase boundaries as marks: four phases a 5 ms cycle (the paper's 200 Hz), so 15 or 16
    # in the 20 ms window, each phase's starts 5 ms apart (to one physics step)
    marks = [t.total_seconds() for t in column(chunks, "/run/cycle/x/events/phase", "sim_time")]
    assert len(marks) in (15, 16)
    phase = np.asarray(res.trace.phase)
    for p in range(4):
        starts = [t for t in marks if phase[np.argmin(np.abs(res.trace.time_s - t))] == p]
        np.testing.assert_allclose(np.diff(starts), 0.005, atol=1.01 * res.timestep_s)
    # the 3D scene: static geoms and body poses over time (the slides at 1:1; the tool-tip
    # error magnified x100)
    assert column(chunks, "/run/scene/x_main/x_main_slide", "Boxes3D:half_sizes")
    assert column(chunks, "/run/scene/spindle/workpiece", "Cylinders3D:radii")
    pos = np.array(column(chunks, "/run/scene/x_main", "Transform3D:translation")).reshape(-1, 3)
    assert pos.shape == (n, 3)
    x0 = machine.model.body("x_main").pos[0]
    np.testing.assert_allclose(pos[:, 0] - x0, res.axes["x"].true_um * 1e-6, atol=1e-9)
    # the circle in the plane
    assert column(chunks, "/run/circle/reference", "LineStrips2D:strips")
    assert len(column(chunks, "/run/circle/position", "Points2D:positions")) == n
    assert "magnified x100 " in _scalar(column(chunks, "/run/scene/magnification",
                                               "TextDocument:text"))
    assert column(chunks, "/run/scene/z_main/tool_tip_trail", "LineStrips3D:strips")


def layout(path):
    """The recording's default layout: [{kind, name, origin, queries}] per view, read back from
    its blueprint with rerun's own reader."""
    reader = rc.RrdReader(str(path))
    views: dict[str, dict] = {}
    for entry in reader.blueprints():
        for ch in reader.store(store=entry).stream():
            rb = ch.to_record_batch()
            parts = str(ch.entity_path).split("/")
            if len(parts) < 3 or parts[1] != "view":
                continue
            v = views.setdefault(parts[2], {"queries": []})
            if "ViewBlueprint:class_identifier" in rb.schema.names:
                for k in ("class_identifier", "display_name", "space_origin"):
                    v[k] = _scalar(rb.column(f"ViewBlueprint:{k}").to_pylist()[0])
            if "ViewContents:query" in rb.schema.names:
                v["queries"] += [q for row in rb.column("ViewContents:query").to_pylist()
                                 for q in (row or [])]
            if "ScalarAxis:range" in rb.schema.names:
                v["range"] = rb.column("ScalarAxis:range").to_pylist()[0]
    return [{"kind": v["class_identifier"], "name": v["display_name"],
             "origin": v["space_origin"], "queries": v["queries"], "range": v.get("range")}
            for v in views.values()]


def with_data(chunks) -> set[str]:
    """Entities that hold data (any component column besides the row and time columns)."""
    return {e for e, rbs in chunks.items()
            if any(":" in n for rb in rbs for n in rb.schema.names)}


def matched(query: str, entities, origin: str = "/") -> set[str]:
    """The entities a ``+ path`` or ``+ path/**`` query of a view includes (``$origin`` is
    the view's origin)."""
    body = query.split(" ", 1)[-1].replace("$origin", origin.rstrip("/"))
    if body.endswith("/**"):
        base = body[:-3]
        return {e for e in entities if e == base or e.startswith(base + "/")}
    return {body} & set(entities)


def check_layout(path):
    """Every view's every query includes at least one entity with data, no query has a
    wildcard rerun cannot match, the error views hold only error series. Returns the views."""
    chunks, _ = read(path)
    data = with_data(chunks)
    views = layout(path)
    assert views
    for v in views:
        assert v["queries"], v["name"]
        for q in v["queries"]:
            assert "*" not in q.split(" ", 1)[-1].removesuffix("/**"), q
            assert not q.startswith("- ") and matched(q, data, v["origin"]), (v["name"], q)
        if " error, reference - position" in v["name"]:
            ents = set().union(*(matched(q, data, v["origin"]) for q in v["queries"]))
            assert ents and all(e.endswith(("/error", "/encoder_error")) for e in ents), ents
    return views, chunks


def test_circle_layout_every_view_shows_data_errors_apart(tmp_path, machine, circle_run):
    path = write_recording(tmp_path / "b.rrd", [RecordedRun("/run", machine, circle_run.result,
                                                            circle=True, controller="pi")],
                           magnification=100.0)
    views, chunks = check_layout(path)
    kinds = [v["kind"] for v in views]
    names = " | ".join(v["name"] for v in views)
    # the lathe and the close-up of the cut; the circle
    assert kinds.count("3D") == 2 and kinds.count("2D") == 1
    # per axis a position and an error view; command, spindle, radial error; four cycle views
    assert kinds.count("TimeSeries") == 2 * 2 + 3 + 4
    # the PZT's extension in a view of its own scale, apart from the slides' displacement
    # (with the phase boundaries as marks on it)
    (ext,) = [v for v in views if "feed PZT extension [um]" in v["name"]]
    assert any(q.endswith("/extension_um") for q in ext["queries"])
    assert all(q.endswith(("/extension_um", "/events/phase")) for q in ext["queries"])
    for needle in ("x position", "z error", "circle, x across, z up", "radial error [um]",
                   "command u (saturates at", "spindle speed", "tool-tip error x100 ",
                   "phase (0 release", "PI run"):
        assert needle in names, needle
    # the error view's scale is the error's: the range holds the tracking error after 0.1 s
    # (1.15 x its 99.5th percentile), far below the 20 um positions
    tr, t = circle_run.result.axes["x"], circle_run.result.time_s
    err = np.abs(np.r_[tr.error_um[t >= 0.1], tr.measured_error_um[t >= 0.1]])
    (xerr,) = [v for v in views if v["name"].startswith("run: x error")]
    half = max(1.15 * np.percentile(err, 99.5), 0.2)  # 0.2 um: a few encoder counts at least
    assert _scalar(xerr["range"]) == pytest.approx(-half, rel=1e-6)
    assert xerr["range"][0][1] == pytest.approx(half, rel=1e-6)
    assert half < 0.1 * np.max(np.abs(tr.true_um))
    # each series carries its style: a name and the controller's colour (never automatic)
    from microlathe_sim.output import palette

    assert column(chunks, "/run/x/true", "SeriesLines:names") == [["PI true"]]
    rgba = column(chunks, "/run/x/true", "SeriesLines:colors")[0][0]
    assert rgba >> 8 == int(palette.CONTROLLER_COLORS["pi"][1:], 16)


def test_one_axis_open_loop_run_has_no_z_circle_or_error_views(tmp_path, machine):
    from controllers import OpenLoop
    from microlathe_sim import RunConfig, ServoLoop

    res = ServoLoop(machine, RunConfig(duration_s=0.05)).run({"x": OpenLoop(command=0.5)})
    path = write_recording(tmp_path / "f.rrd", [RecordedRun("/run", machine, res)])
    views, chunks = check_layout(path)
    names = " | ".join(v["name"] for v in views)
    assert "x position" in names
    assert not any(n in names for n in ("z position", "z error", "x error", "circle",
                                        "program", "cutting", "cycle"))
    assert not any(e.startswith(("/run/z/", "/run/circle")) for e in chunks)
    assert "/run/x/reference" not in chunks and "/run/x/error" not in chunks


def test_overlaid_controllers_carry_distinct_colours_and_names(tmp_path, machine):
    """As in reproduce: one tab per trajectory, its controllers overlaid, each in its own
    colour and legend name; one reference; the cycle views say whose run they show."""
    kinds = {"pi": ("pi", {}), "rm": ("rm", {}),
             "rm_tustin": ("rm", {"rm.discretization": "tustin"})}
    runs = [RecordedRun(f"/sine/{c}", machine,
                        run_trajectory("sine", kind, machine=machine, duration_s=0.1,
                                       settings=settings,
                                       config_overrides={"trace_window_s": (0.05, 0.06)}
                                       ).result, controller=c)
            for c, (kind, settings) in kinds.items()]
    path = write_recording(tmp_path / "r.rrd", runs)
    views, chunks = check_layout(path)
    colours = {c: column(chunks, f"/sine/{c}/x/true", "SeriesLines:colors")[0][0]
               for c in ("pi", "rm", "rm_tustin")}
    assert len(set(colours.values())) == 3
    legend = {c: column(chunks, f"/sine/{c}/x/error", "SeriesLines:names")[0][0]
              for c in ("pi", "rm", "rm_tustin")}
    assert legend == {"pi": "PI true error", "rm": "RM eq. 12 true error",
                      "rm_tustin": "RM Tustin true error"}
    (pos,) = [v for v in views if v["name"].startswith("sine: x position [um]")]
    refs = [q for q in pos["queries"] if q.endswith("/reference")]
    assert refs == ["+ /sine/pi/x/reference"]  # the reference once, not once per controller
    assert any("sine, PI run" in v["name"] for v in views if "cycle" in v["name"])
    # each controller's clamp/push cycle (RM's limit cycle at the drive, not only PI's)
    for who in ("PI", "RM eq. 12", "RM Tustin"):
        assert any(f"sine, {who} run" in v["name"] for v in views if "cycle" in v["name"])
    # the busiest command drawn first (behind): RM's bang-bang never buries PI's
    (cmd,) = [v for v in views if v["name"].startswith("sine: command u")]
    order = [q.split("/")[2] for q in cmd["queries"] if q.endswith("/command")]
    spread = {c: float(np.std(r.result.axes["x"].command)) for c, r in
              zip(kinds, runs, strict=True)}
    assert order == sorted(spread, key=lambda c: -spread[c])


def _worker_writes(args):
    path, seconds = args
    from microlathe_sim import Machine
    from microlathe_sim.experiments.closed_loop import run_trajectory as run
    from microlathe_sim.output.recording import RecordedRun as R
    from microlathe_sim.output.recording import write_recording as write

    mach = Machine.load()
    ex = run("sine", "pi", machine=mach, duration_s=seconds)
    write(path, [R("/run", mach, ex.result)])
    return ex.result.time_s.size


@pytest.mark.slow
def test_recordings_written_by_parallel_workers_are_complete(tmp_path):
    paths = [str(tmp_path / f"w{i}.rrd") for i in range(2)]
    with ProcessPoolExecutor(2, mp_context=get_context("spawn")) as pool:
        sizes = list(pool.map(_worker_writes, [(p, 0.2 + 0.1 * i) for i, p in enumerate(paths)]))
    for p, n in zip(paths, sizes, strict=True):
        chunks, views = read(p)
        assert len(column(chunks, "/run/x/true", "Scalars:scalars")) == n
        assert views


def test_run_command_writes_a_recording(tmp_path):
    path = tmp_path / "run.rrd"
    microlathe("run", "--trajectory", "step", "--controller", "pi", "--duration", "0.2",
               "--rrd", str(path))
    chunks, views = read(path)
    assert len(column(chunks, "/run/x/true", "Scalars:scalars")) == 41
    assert "/run/cycle/x/extension_um" in chunks and views
    path = tmp_path / "feed.rrd"
    microlathe("feed", "--duration", "0.2", "--rrd", str(path))
    assert "/run/x/command" in read(path)[0]


def test_view_without_a_display_says_how_to_open_it(tmp_path):
    path = tmp_path / "v.rrd"
    microlathe("hold", "--duration", "0.05", "--feed-first", "0", "--rrd", str(path))
    env_display = {k: os.environ.pop(k) for k in ("DISPLAY", "WAYLAND_DISPLAY") if k in os.environ}
    try:
        out = microlathe("view", str(path), check=False)
    finally:
        os.environ.update(env_display)
    assert out.returncode == 1
    assert f"rerun {path}" in out.stderr and "no display" in out.stderr
    missing = microlathe("view", str(tmp_path / "none.rrd"), check=False)
    assert missing.returncode == 2 and "does not exist" in missing.stderr


def test_error_magnification_shows_the_error_as_a_third_of_a_millimetre():
    from microlathe_sim.output.views import error_magnification

    # the 1-2-5 factor at or below 0.3 mm / p99.5 of |error|
    assert error_magnification([np.full(10, 0.5)]) == 500.0  # 0.5 um: 0.25 mm
    assert error_magnification([np.full(10, 3.0)]) == 100.0  # 3 um: 0.3 mm
    assert error_magnification([np.zeros(3)]) == 10000.0
    assert error_magnification([np.full(3, 1e4)]) == 1.0
