"""Readers and writers: delimited text / CSV, NI TDMS, UFF dataset 58."""

from __future__ import annotations

import numpy as np
import pytest

from hsiloop import HsiloopError
from hsiloop.configurations import configuration_a
from hsiloop.measurements import estimate_frf, read_delimited, simulate_hits, write_frf_csv, write_record_csv
from hsiloop.measurements.tdms import read_tdms


@pytest.fixture
def hit():
    return simulate_hits(configuration_a(), rng=21, n_hits=1)[0]


def test_lab_export_three_whitespace_columns_at_128_hz(tmp_path):
    # vertical acceleration, horizontal acceleration, force; zeros before the impact.
    rng = np.random.default_rng(0)
    n = 128 * 20
    force = np.zeros(n)
    force[512:514] = [400.0, 150.0]
    vertical = np.where(np.arange(n) >= 512, 0.1 * np.sin(np.arange(n) / 4.0), 0.0)
    horizontal = np.where(np.arange(n) >= 512, 0.01 * rng.normal(size=n), 0.0)
    path = tmp_path / "lab.txt"
    np.savetxt(path, np.column_stack([vertical, horizontal, force]), fmt="%.8e")
    record = read_delimited(
        path, force_column=2, response_columns=[0, 1], response_names=["vertical", "horizontal"], sampling_rate_hz=128
    )
    assert record.sampling_rate_hz == 128.0 and record.n_samples == n
    np.testing.assert_allclose(record.force, force, rtol=1e-8)
    np.testing.assert_allclose(record.response("horizontal"), horizontal, rtol=1e-8, atol=1e-12)
    assert record.source == str(path)


def test_csv_round_trip_with_a_time_column(tmp_path, hit):
    path = write_record_csv(hit, tmp_path / "hit.csv")
    back = read_delimited(
        path,
        delimiter=",",
        skip_rows=1,
        time_column=0,
        force_column=1,
        response_columns=[2],
        response_names=["acceleration"],
    )
    assert back.sampling_rate_hz == pytest.approx(150.0, rel=1e-9)
    np.testing.assert_allclose(back.force, hit.force, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(back.responses, hit.responses, rtol=1e-9, atol=1e-12)


def test_frf_csv(tmp_path, hit):
    frf = estimate_frf([hit])
    path = write_frf_csv(frf, tmp_path / "frf.csv")
    lines = path.read_text().splitlines()
    assert lines[0].startswith("# form=accelerance")
    data = np.loadtxt(path, delimiter=",", skiprows=2)
    np.testing.assert_allclose(data[1:, 2] + 1j * data[1:, 3], frf.h1[1:], rtol=1e-10)
    np.testing.assert_allclose(data[:, 1], frf.omega_rad_s)


def test_delimited_bad_input(tmp_path):
    good = tmp_path / "good.txt"
    np.savetxt(good, np.column_stack([np.arange(10) / 10, np.r_[0, 5, np.zeros(8)], np.ones(10)]))
    with pytest.raises(HsiloopError, match=r"missing.txt: record file not found"):
        read_delimited(tmp_path / "missing.txt", force_column=1, response_columns=[2], sampling_rate_hz=10)
    with pytest.raises(HsiloopError, match=r"response_columns 7 is not a column; the file has columns 0..2"):
        read_delimited(good, force_column=1, response_columns=[7], sampling_rate_hz=10)
    with pytest.raises(HsiloopError, match="give exactly one of sampling_rate_hz and time_column"):
        read_delimited(good, force_column=1, response_columns=[2])
    uneven = tmp_path / "uneven.txt"
    np.savetxt(uneven, np.column_stack([np.r_[0, 0.1, 0.3, 0.4], [0, 5, 0, 0], [1, 1, 1, 1]]))
    with pytest.raises(HsiloopError, match="time column 0 must increase in uniform steps"):
        read_delimited(uneven, time_column=0, force_column=1, response_columns=[2])
    truncated = tmp_path / "truncated.txt"
    truncated.write_text("0.0 1.0 2.0\n0.1 3.0\n")
    with pytest.raises(HsiloopError, match="truncated.txt: expected rows of numbers with the same number of columns"):
        read_delimited(truncated, force_column=1, response_columns=[2], sampling_rate_hz=10)
    nan = tmp_path / "nan.txt"
    nan.write_text("0 1 2\n0 nan 2\n")
    with pytest.raises(HsiloopError, match=r"nan.txt': channel 'force' must hold finite samples"):
        read_delimited(nan, force_column=1, response_columns=[2], sampling_rate_hz=10)


def _write_tdms(path, hit, increment=None, extra_length=0):
    from nptdms import ChannelObject, GroupObject, TdmsWriter

    dt = 1.0 / hit.sampling_rate_hz if increment is None else increment
    props = {"wf_increment": dt, "wf_start_offset": 0.0}
    with TdmsWriter(str(path)) as writer:
        writer.write_segment(
            [
                GroupObject("Impact"),
                ChannelObject("Impact", "Hammer", hit.force, properties={**props, "unit_string": "N"}),
                ChannelObject(
                    "Impact",
                    "Accel",
                    np.r_[hit.response(0), np.zeros(extra_length)],
                    properties={**props, "unit_string": "m/s^2"},
                ),
            ]
        )


def test_tdms_as_a_compactdaq_writes_it(tmp_path, hit):
    path = tmp_path / "hit.tdms"
    _write_tdms(path, hit)
    record = read_tdms(path, force_channel="Hammer", response_channels=["Accel"])
    assert record.sampling_rate_hz == pytest.approx(150.0)
    np.testing.assert_array_equal(record.force, hit.force)
    np.testing.assert_array_equal(record.response("Accel"), hit.response(0))
    assert (record.force_unit, record.response_unit) == ("N", "m/s^2")


def test_tdms_bad_input(tmp_path, hit):
    path = tmp_path / "hit.tdms"
    _write_tdms(path, hit)
    with pytest.raises(HsiloopError, match="group 'Impact' has no channel 'Force'; channels are Hammer, Accel"):
        read_tdms(path, force_channel="Force", response_channels=["Accel"])
    with pytest.raises(HsiloopError, match="no group 'Other'; groups are Impact"):
        read_tdms(path, force_channel="Hammer", response_channels=["Accel"], group="Other")
    with pytest.raises(HsiloopError, match="no such file"):
        read_tdms(tmp_path / "none.tdms", force_channel="Hammer", response_channels=["Accel"])
    data = path.read_bytes()
    broken = tmp_path / "broken.tdms"
    broken.write_bytes(b"NOTATDMS" + data[8:200])
    with pytest.raises(HsiloopError, match="broken.tdms: not a readable TDMS file"):
        read_tdms(broken, force_channel="Hammer", response_channels=["Accel"])
    longer = tmp_path / "longer.tdms"
    _write_tdms(longer, hit, extra_length=5)
    with pytest.raises(HsiloopError, match="channels must have equal lengths, received 'Hammer' 3000, 'Accel' 3005"):
        read_tdms(longer, force_channel="Hammer", response_channels=["Accel"])


def test_uff58_time_series_and_frf_round_trip(tmp_path, hit):
    pyuff = pytest.importorskip("pyuff")
    from hsiloop.measurements.uff import read_uff58, write_uff58_frf, write_uff58_record

    path = write_uff58_record(hit, tmp_path / "hit.uff")
    back = read_uff58(path)
    assert back.sampling_rate_hz == 150.0
    # Written in ASCII with 12 significant digits.
    np.testing.assert_allclose(back.force, hit.force, rtol=1e-11, atol=1e-9)
    np.testing.assert_allclose(back.responses, hit.responses, rtol=1e-11, atol=1e-13)
    frf = estimate_frf([hit], exponential_tau_s=3.0)
    frf_path = write_uff58_frf(frf, tmp_path / "frf.uff")
    dataset = pyuff.UFF(str(frf_path)).read_sets()
    assert (
        dataset["func_type"] == 4
        and dataset["ordinate_spec_data_type"] == 12
        and dataset["orddenom_spec_data_type"] == 13
    )
    assert "tau = 3 s" in dataset["id2"]
    np.testing.assert_allclose(dataset["x"], frf.frequency_hz, rtol=1e-9)
    np.testing.assert_allclose(dataset["data"], frf.h1, rtol=1e-10)


def test_uff58_bad_input(tmp_path):
    pytest.importorskip("pyuff")
    from hsiloop.measurements.uff import read_uff58

    with pytest.raises(HsiloopError, match="no such file"):
        read_uff58(tmp_path / "none.uff")
    junk = tmp_path / "junk.uff"
    junk.write_text("    -1\n    58\nthis is not a dataset\n")
    with pytest.raises(HsiloopError, match="junk.uff: (not a readable UFF file|expected dataset-58 time series)"):
        read_uff58(junk)
