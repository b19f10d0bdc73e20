"""Hostile and unusual inputs to the readers (issue 24): a compression bomb in a result's
sidecar, pose files of controllers (delimiters, decimal commas, two rotation layouts), ViSP
series paired by station number and ViSP units, and how a file was read echoed in the result."""

from __future__ import annotations

import io
import zipfile

import numpy as np
import pytest

from conftest import seeded
from handeye import calibrate, se3, simulate
from handeye.cli import main
from handeye.errors import InputFileError
from handeye.io import read_result, write_result
from handeye.io import results


def _stations(n=12, seed=31):
    rng = seeded(seed)
    return simulate.add_noise(rng, simulate.stations(rng, n), robot_rot=1e-4, sensor_rot=1e-3, sensor_trans=1e-3)


# ---- the result's per-station sidecar ---------------------------------------------------------

@pytest.fixture
def sidecar_result(tmp_path, monkeypatch):
    monkeypatch.setattr(results, "STATIONS_INLINE_MAX", 6)
    st = _stations()
    out = tmp_path / "out.yaml"
    write_result(calibrate(st.base_T_gripper, st.cam_T_target, refine=False), out)
    return out, tmp_path / "out.yaml.stations.npz"


def _rewrite(side, members: dict, compression=zipfile.ZIP_STORED):
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=compression) as zf:
        for name, data in members.items():
            zf.writestr(name, data)
    side.write_bytes(buf.getvalue())


def _npy(a) -> bytes:
    buf = io.BytesIO()
    np.save(buf, a)
    return buf.getvalue()


def _members(side) -> dict:
    with zipfile.ZipFile(side) as zf:
        return {i.filename: zf.read(i) for i in zf.infolist()}


def test_sidecar_reads_back_and_compressed_sidecars_are_accepted(sidecar_result):
    out, side = sidecar_result
    before = read_result(out)
    _rewrite(side, _members(side), zipfile.ZIP_DEFLATED)
    after = read_result(out)
    assert after["residuals"]["rotation_deg"]["per_station"] == before["residuals"]["rotation_deg"]["per_station"]
    assert len(after["samples"]["base_T_gripper"]) == 12


def test_sidecar_compression_bomb_is_refused_before_it_expands(sidecar_result, monkeypatch):
    out, side = sidecar_result
    members = _members(side)
    # a residual array of 200 MB of zeros: 200 kB deflated
    big = np.zeros(25_000_000)
    members["residual_rot_deg.npy"] = _npy(big)
    _rewrite(side, members, zipfile.ZIP_DEFLATED)
    assert side.stat().st_size < 1_000_000
    import tracemalloc

    tracemalloc.start()
    try:
        with pytest.raises(InputFileError, match=r"stations\.npz: .*compression bomb"):
            read_result(out)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 20e6          # refused from the zip directory, nothing decompressed


def test_sidecar_array_of_another_length_is_refused_naming_the_member(sidecar_result):
    out, side = sidecar_result
    members = _members(side)
    members["residual_trans_mm.npy"] = _npy(np.zeros(13))
    _rewrite(side, members)
    with pytest.raises(InputFileError, match=r"residual_trans_mm\.npy.*shape \(13,\).*12 stations need shape \(12,\)"):
        read_result(out)
    members["residual_trans_mm.npy"] = _npy(np.zeros(12, dtype=np.int64))
    _rewrite(side, members)
    with pytest.raises(InputFileError, match=r"residual_trans_mm\.npy.*dtype int64"):
        read_result(out)


def test_sidecar_station_count_must_match_the_result(sidecar_result):
    out, _ = sidecar_result
    text = out.read_text()
    assert "  n_stations: 12\n" in text
    out.write_text(text.replace("  n_stations: 12\n", "  n_stations: 1000000000\n", 1))
    with pytest.raises(InputFileError, match=r"stations_file\.n_stations: 1000000000 is not the result's n_stations 12"):
        read_result(out)


def test_cli_refuses_a_bomb_with_exit_1_and_one_line(sidecar_result, capsys):
    out, side = sidecar_result
    members = _members(side)
    members["base_T_gripper.npy"] = _npy(np.zeros((4_000_000, 7)))
    _rewrite(side, members, zipfile.ZIP_DEFLATED)
    report = out.parent / "report.html"
    assert main(["report", str(out), "-o", str(report)]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "compression bomb" in err[0] and "stations.npz" in err[0]
    assert not report.exists()
