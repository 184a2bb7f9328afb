"""Logs in: ``read_log`` reads each format into the same arrays, and each bad log is one
line naming the file, the line and the column."""

import json
import re

import numpy as np
import pytest
from helpers import microlathe

from microlathe_sim.errors import MicrolatheError
from microlathe_sim.logs import LogError, parse_columns, read_log
from microlathe_sim.output import trace

COUNT_UM = 0.0625
N = 40
COUNTS = np.cumsum(np.arange(N) % 5)  # whole counts, rising unevenly
X_UM = COUNTS * COUNT_UM              # exact: a count is 2^-4 um
Z_UM = -2 * COUNTS * COUNT_UM


def _write(path, text: str):
    path.write_text(text)
    return path


def _comma_csv(tmp_path, times, x_um=X_UM, name="log.csv"):
    """A plain comma CSV of our own names (time_s, x_encoder_um, x_command): line 1 the
    header, sample i on line i + 2."""
    lines = ["time_s,x_encoder_um,x_command"]
    lines += [f"{float(t)!r},{float(x)!r},{0.1 * i!r}"
              for i, (t, x) in enumerate(zip(times, x_um, strict=True))]
    return _write(tmp_path / name, "\n".join(lines) + "\n")


def test_a_halscope_semicolon_export_reads_in_um(tmp_path):
    """halscope: pins in mm (machine units), ';' after every value, no time column: the
    samples are the stated sampling period apart; joint 0 is x, joint 1 is z."""
    rows = [f"{x / 1e3:+.14f};{x / 1e3 + 0.001:+.14f};{z / 1e3:+.14f};"
            for x, z in zip(X_UM, Z_UM, strict=True)]
    path = _write(tmp_path / "scope.csv", "Sampling period is 5000000 ns\n"
                  "joint.0.pos-fb;joint.0.pos-cmd;joint.1.motor-pos-fb;\n" + "\n".join(rows))
    log = read_log(path)
    # %.14f of mm keeps 1e-14 mm = 1e-11 um: far below a count, so the readings come back to
    # within 1e-9 um of the counts written
    assert np.allclose(log.axes["x"].encoder_um, X_UM, rtol=0, atol=1e-9)
    assert np.allclose(log.axes["z"].encoder_um, Z_UM, rtol=0, atol=1e-9)
    assert np.allclose(log.axes["x"].reference_um, X_UM + 1.0, rtol=0, atol=1e-9)
    assert log.axes["x"].command is None and log.axes["z"].reference_um is None
    assert np.allclose(log.time_s, np.arange(N) * 0.005, rtol=0, atol=1e-15)
    assert log.servo_period_s == pytest.approx(0.005, rel=1e-12)


def test_halscopes_name_value_lines_read_too(tmp_path):
    """The older export: ``name value`` pairs on each line after the period line."""
    rows = [f"joint.0.pos-fb {x / 1e3:+.14f} joint.1.pos-fb {z / 1e3:+.14f} "
            for x, z in zip(X_UM, Z_UM, strict=True)]
    path = _write(tmp_path / "old.txt", "Sampling period is 5000000 ns \n\n" + "\n".join(rows))
    log = read_log(path)
    assert np.allclose(log.axes["z"].encoder_um, Z_UM, rtol=0, atol=1e-9)


def test_a_comma_csv_with_a_column_map_converts_its_units(tmp_path):
    """Our names on the left, their units the file's: ms and mm become s and um."""
    lines = ["t,pos,u,other"] + [f"{5.0 * i},{float(x) / 1e3!r},{0.5 * i},7"
                                 for i, x in enumerate(X_UM)]
    path = _write(tmp_path / "plain.csv", "\n".join(lines))
    log = read_log(path, parse_columns("time_ms=t,x_encoder_mm=pos,x_command=u"))
    assert np.allclose(log.time_s, np.arange(N) * 0.005, rtol=0, atol=1e-15)
    assert np.allclose(log.axes["x"].encoder_um, X_UM, rtol=0, atol=1e-9)
    assert np.array_equal(log.axes["x"].command, 0.5 * np.arange(N))
    assert list(log.axes) == ["x"]


def _times(**change):
    t = np.arange(N) * 0.005
    for i, v in change.items():
        t[int(i[1:])] = v
    return t


@pytest.mark.parametrize("times, line, needle", [
    # sample 10 at 5.7 ms after sample 9 (14 % long), the next one 4.3 ms later
    (_times(i10=0.0507), 12, "jitter: the interval before this sample is 5.7 ms"),
    (np.delete(np.arange(N + 1) * 0.005, 20), 22, "a gap of 10 ms"),
    (_times(i15=0.07), 17, "is not after the previous sample's"),
])
def test_bad_sample_times_are_one_line_with_the_line_number(tmp_path, times, line, needle):
    path = _comma_csv(tmp_path, times, X_UM[:len(times)])
    with pytest.raises(LogError, match=needle) as err:
        read_log(path)
    assert str(err.value).startswith(f"{path}:{line}: column time_s: ")
    assert "\n" not in str(err.value)


def test_a_period_that_is_not_5_ms_is_refused_or_decimated(tmp_path):
    """A 1 ms log: refused, saying what it has; with resample every 5th sample (the same
    instants as a 5 ms log's)."""
    t = np.arange(5 * N) * 0.001
    x = np.repeat(X_UM, 5)
    path = _comma_csv(tmp_path, t, x)
    with pytest.raises(LogError, match="the servo period is 1 ms .*not 5 ms; --resample"):
        read_log(path)
    log = read_log(path, resample=True)
    assert np.array_equal(log.axes["x"].encoder_um, x[::5])
    assert np.array_equal(log.time_s, t[::5])
    assert log.servo_period_s == pytest.approx(0.005, rel=1e-9)


def test_readings_off_the_encoder_grid_name_the_resolution(tmp_path):
    """Readings on a 0.05 um grid are off the 0.0625 um one (the first, 0.05 counts off, at
    sample 1); read with their own resolution they pass."""
    x = np.arange(N) * 0.05
    path = _comma_csv(tmp_path, np.arange(N) * 0.005, x)
    with pytest.raises(LogError, match=r":3: column x_encoder_um: reading 0.05 um is 0.2 of a "
                                       "count off the 0.0625 um encoder grid"):
        read_log(path)
    assert np.array_equal(read_log(path, encoder_resolution_um=0.05).axes["x"].encoder_um, x)


def test_nan_rows_are_named(tmp_path):
    path = _comma_csv(tmp_path, np.arange(N) * 0.005)
    lines = path.read_text().splitlines()
    lines[8] = lines[8].split(",")[0] + ",nan,0.0"
    path.write_text("\n".join(lines))
    with pytest.raises(LogError, match=r":9: column x_encoder_um: NaN"):
        read_log(path)


@pytest.mark.parametrize("header, needle", [
    ("time_s,pos", "no encoder column (columns: time_s, pos)"),
    ("time_s,x_encoder_um,x_encoder_mm", "'x_encoder_um' and 'x_encoder_mm' could both be "
                                         "x_encoder"),
    ("time_s,x_encoder_furlong", "unit 'furlong' of x_encoder_furlong is unknown"),
    ("time,x_encoder_um", "column time has no unit suffix"),
])
def test_columns_that_cannot_be_read_are_named(tmp_path, header, needle):
    rows = [",".join([f"{0.005 * i!r}"] + ["0.0"] * header.count(",")) for i in range(N)]
    path = _write(tmp_path / "c.csv", header + "\n" + "\n".join(rows))
    with pytest.raises(LogError, match=re.escape(needle)):
        read_log(path)


def test_halscopes_two_feedback_pins_of_one_joint_are_ambiguous(tmp_path):
    rows = ";".join(["+0.0"] * 2) + ";"
    path = _write(tmp_path / "s.csv", "Sampling period is 5000000 ns\n"
                  "joint.0.pos-fb;joint.0.motor-pos-fb;\n" + "\n".join([rows] * N))
    with pytest.raises(LogError, match=r"s.csv:2: columns 'joint.0.pos-fb' and "
                                       "'joint.0.motor-pos-fb' could both be x_encoder"):
        read_log(path)


def test_a_missing_h5py_is_one_clear_line(tmp_path, monkeypatch):
    import builtins

    real = builtins.__import__

    def no_h5py(name, *a, **k):
        if name == "h5py":
            raise ImportError("no h5py")
        return real(name, *a, **k)

    monkeypatch.setattr(builtins, "__import__", no_h5py)
    path = _write(tmp_path / "m.mat", "")
    with pytest.raises(LogError, match=r"needs h5py: pip install 'microlathe\[hdf5\]'"):
        read_log(path)


def test_an_hdf5_file_reads_when_h5py_is_there(tmp_path):
    h5py = pytest.importorskip("h5py")
    path = tmp_path / "log.mat"
    with h5py.File(path, "w") as f:
        f["t"] = (np.arange(N) * 0.005).reshape(1, -1)  # MATLAB's row vector
        f["x"] = X_UM.reshape(1, -1)
    log = read_log(path, {"time_s": "t", "x_encoder_um": "x"})
    assert np.array_equal(log.axes["x"].encoder_um, X_UM)


def test_log_error_is_an_input_error():
    assert issubclass(LogError, MicrolatheError)


@pytest.fixture(scope="module")
def pi_run():
    from microlathe_sim.experiments.closed_loop import run_trajectory

    return run_trajectory("step", "pi", duration_s=0.35).result


@pytest.mark.parametrize("suffix", [".parquet", ".csv"])
def test_a_trace_reads_back_through_read_log(tmp_path, pi_run, suffix):
    """The round trip: a --trace file read by read_log gives the run's own arrays."""
    path = trace.write_trace(tmp_path / f"t{suffix}", trace.trace_columns(pi_run),
                             {"settings": {"pi.kp": 0.4}})
    log = read_log(path)
    assert np.array_equal(log.time_s, pi_run.time_s)
    assert log.servo_period_s == pytest.approx(pi_run.servo_period_s, rel=1e-12)
    for a in ("x", "z"):
        tr = pi_run.axes[a]
        assert np.array_equal(log.axes[a].encoder_um, tr.measured_um)
        assert np.array_equal(log.axes[a].command, tr.command)
        assert np.array_equal(log.axes[a].reference_um, tr.reference_um)
        assert np.array_equal(log.axes[a].mode, tr.mode)
    assert log.meta["settings"] == {"pi.kp": 0.4}


def test_log_check_prints_what_it_found(tmp_path):
    path = _comma_csv(tmp_path, np.arange(N) * 0.005)
    out = json.loads(microlathe("log-check", path, "--json").stdout)
    assert out["samples"] == N and out["axes"]["x"]["command"] is True
    assert out["span_s"] == pytest.approx(0.005 * (N - 1), rel=1e-12)
    assert out["axes"]["x"]["encoder_range_um"] == X_UM[-1]
    bad = microlathe("log-check", path, "--columns", "x_encoder_um=nope", check=False)
    assert bad.returncode == 2 and "no column 'nope'" in bad.stderr
    assert len(bad.stderr.strip().splitlines()) == 1
