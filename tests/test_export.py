"""Exports for controllers, each checked against the recording it came from."""

import dataclasses

import numpy as np
import pytest

import tracker
from tracker.hexapod.kinematics import leg_lengths_m
from tracker.linalg import rot_x, rot_z
from tracker.record.export import POSE_COLUMNS, PVT_COLUMNS, SETPOINT_COLUMNS, read_export, recorded_geometry

from helpers import run


def _rot_y(angle):
    c, s = np.cos(angle), np.sin(angle)
    out = np.zeros(np.shape(angle) + (3, 3))
    out[..., 0, 0], out[..., 0, 2], out[..., 1, 1], out[..., 2, 0], out[..., 2, 2] = c, s, 1.0, -s, c
    return out


@pytest.fixture(scope="module", params=["tilt", "paper"])
def recording(request, tmp_path_factory):
    from tracker.cli.main import main

    path = tmp_path_factory.mktemp("export") / f"{request.param}.mcap"
    with pytest.raises(SystemExit) as info:
        main(["plan", "--config", "paper", "--start", "2026-12-14T00:00:00Z", "--rate", "10", "--orientation",
              request.param, "--out", str(path)])
    assert info.value.code == 0
    return path


def _columns(header, rows):
    table = np.array(rows)
    return {name: table[:, i] for i, name in enumerate(header)}


def test_setpoint_csv_holds_the_recording(recording, tmp_path, capsys):
    trj = tracker.read_trajectory(recording)
    path = tmp_path / "legs.csv"
    code, out, _ = run(capsys, "export", str(recording), "--csv", str(path))
    assert code == 0 and f"{len(trj.time_ns)} setpoints written" in out
    comments, header, rows = read_export(path)
    assert header == SETPOINT_COLUMNS and len(rows) == len(trj.time_ns)
    assert any(c.startswith("t_s: seconds since ") for c in comments)
    assert sum(c.startswith("leg ") for c in comments) == 6  # which leg is which joint
    c = _columns(header, rows)
    length = np.stack([c[f"length_mm_{i}"].astype(float) for i in range(1, 7)], -1)
    acceleration = np.stack([c[f"acceleration_mm_s2_{i}"].astype(float) for i in range(1, 7)], -1)
    flags = np.stack([c[f"flags_{i}"].astype(int) for i in range(1, 7)], -1)
    assert np.allclose(length, trj.length_mm, atol=5e-5)
    assert np.allclose(acceleration, trj.acceleration_mm_s2, atol=5e-4)
    assert np.array_equal(flags, trj.flags) and np.array_equal(c["pose_flags"].astype(int), trj.pose_flags)
    assert np.array_equal(c["within_limits"].astype(int).astype(bool), trj.within_limits.all(axis=1))
    assert np.allclose(c["t_s"].astype(float), (trj.time_ns - trj.time_ns[0]) / 1e9, atol=1e-9)
    assert set(c["phase"]) <= {"park", "approach", "track", "return"}


def test_resampled_setpoints_meet_the_recorded_ones_on_common_times(recording, tmp_path, capsys):
    trj = tracker.read_trajectory(recording)
    path = tmp_path / "r.csv"
    code, _, _ = run(capsys, "export", str(recording), "--csv", str(path), "--rate", "40")
    _, header, rows = read_export(path)
    c = _columns(header, rows)
    t = np.rint(c["t_s"].astype(float) * 1e9).astype(np.int64) + trj.time_ns[0]
    assert np.all(np.diff(t) == 25_000_000)
    common = np.isin(t, trj.time_ns)
    assert common.sum() == len(trj.time_ns)
    length = np.stack([c[f"length_mm_{i}"].astype(float) for i in range(1, 7)], -1)
    assert np.allclose(length[common], trj.length_mm, atol=5e-5)


@pytest.mark.parametrize("rate", [None, 2.0])
def test_the_cubic_through_the_pvt_points_reproduces_the_recorded_lengths(recording, tmp_path, capsys, rate):
    from tracker.linalg import hermite

    trj = tracker.read_trajectory(recording)
    path = tmp_path / "p.pvt"
    args = ["export", str(recording), "--pvt", str(path), "--json"] + (["--rate", str(rate)] if rate else [])
    code, out, _ = run(capsys, *args)
    import json

    stated = json.loads(out)["pvt"]["max_error_mm"]
    comments, header, rows = read_export(path)
    assert header == PVT_COLUMNS
    c = _columns(header, rows)
    knots = c["t_s"].astype(float)
    assert np.allclose(np.diff(knots), c["dt_s"].astype(float)[1:], atol=1e-9)
    position = np.stack([c[f"position_mm_{i}"].astype(float) for i in range(1, 7)], -1)
    velocity = np.stack([c[f"velocity_mm_s_{i}"].astype(float) for i in range(1, 7)], -1)
    recorded_s = (trj.time_ns - trj.time_ns[0]) / 1e9
    inside = recorded_s <= knots[-1] + 1e-9
    replay = hermite(knots, position, velocity, recorded_s[inside])  # what a PVT controller executes
    error = np.max(np.abs(replay - trj.length_mm[inside]))
    assert error == pytest.approx(stated, abs=1e-9)
    assert any(f"within {stated:.4f} mm" in line for line in comments)
    assert error < (2e-4 if rate is None else 0.02)  # mm: the recorded decimals; at 2 Hz the moves' cubics


def test_inverse_kinematics_of_the_exported_poses_returns_the_recorded_lengths(recording, tmp_path, capsys):
    trj = tracker.read_trajectory(recording)
    path = tmp_path / "poses.csv"
    code, _, _ = run(capsys, "export", str(recording), "--poses", str(path))
    assert code == 0
    comments, header, rows = read_export(path)
    assert header == POSE_COLUMNS and any("R = Rz(w) Ry(v) Rx(u)" in line for line in comments)
    c = _columns(header, rows)
    position = np.stack([c[k].astype(float) for k in ("x_mm", "y_mm", "z_mm")], -1) / 1e3
    u, v, w = (np.radians(c[k].astype(float)) for k in ("u_deg", "v_deg", "w_deg"))
    rotation = rot_z(w) @ _rot_y(v) @ rot_x(u)  # the stated order, built independently of the exporter
    lengths = leg_lengths_m(position, rotation, recorded_geometry(trj)) * 1e3
    assert np.max(np.abs(lengths - trj.length_mm)) < 2e-4  # mm: the exported decimals


def test_export_needs_a_target_and_distinct_files(recording, tmp_path, capsys):
    code, _, err = run(capsys, "export", str(recording))
    assert code == 2 and "give at least one of --csv" in err
    code, _, err = run(capsys, "export", str(recording), "--csv", str(tmp_path / "a"), "--pvt", str(tmp_path / "a"))
    assert code == 2 and "must name different files" in err
    assert list(tmp_path.iterdir()) == []


# ------------------------------------------------------------- the numpy rows against csv.writer

def _reference_rows(trajectory, rate_hz, kind):
    """The straightforward rows: f-strings of the rounded values, as csv.writer is given them."""
    from tracker.record.export import platform_rotation, resample_trajectory, uvw_from_rotation
    from tracker.timeutil import iso_ns

    c = resample_trajectory(trajectory, rate_hz)
    t0 = int(c["time_ns"][0])
    times = c["time_ns"].tolist()
    fixed = lambda values, d: [f"{x:.{d}f}" for x in np.round(np.asarray(values, dtype=float), d).tolist()]  # noqa: E731
    if kind == "csv":
        within = np.asarray(c["within_limits"]).all(axis=1)
        return [[iso_ns(ns), f"{(ns - t0) / 1e9:.9f}", str(c["phase"][i]), *fixed(c["length_mm"][i], 4),
                 *fixed(c["velocity_mm_s"][i], 4), *fixed(c["acceleration_mm_s2"][i], 3),
                 *[str(int(f)) for f in c["flags"][i]], str(int(c["pose_flags"][i])), str(int(within[i]))]
                for i, ns in enumerate(times)]
    if kind == "pvt":
        previous = t0
        rows = []
        for i, ns in enumerate(times):
            pairs = [x for leg in zip(fixed(c["length_mm"][i], 4), fixed(c["velocity_mm_s"][i], 4)) for x in leg]
            rows.append([f"{(ns - t0) / 1e9:.9f}", f"{(ns - previous) / 1e9:.9f}", *pairs])
            previous = ns
        return rows
    position = np.asarray(recorded_geometry(trajectory).home_position_m) * 1e3
    u, v, w = uvw_from_rotation(platform_rotation(c["alpha_rad"], c["beta_rad"], c["yaw_rad"]))
    angles = np.degrees(np.stack([u, v, w], -1))
    return [[iso_ns(ns), f"{(ns - t0) / 1e9:.9f}", str(c["phase"][i]), *fixed(position, 6), *fixed(angles[i], 9)]
            for i, ns in enumerate(times)]


@pytest.mark.parametrize("rate", [None, 7.3])
def test_the_rows_are_what_csv_writer_writes(recording, tmp_path, capsys, rate):
    import csv
    import io

    trj = tracker.read_trajectory(recording)
    velocity = trj.velocity_mm_s.copy()
    velocity[0, :3] = [-0.00001, -0.0, 0.00004]  # rounds to -0.0000, -0.0000, 0.0000
    trj = dataclasses.replace(trj, velocity_mm_s=velocity)
    from tracker.record.export import write_poses, write_pvt, write_setpoints

    for kind, write, header in (("csv", write_setpoints, SETPOINT_COLUMNS), ("pvt", write_pvt, PVT_COLUMNS),
                                ("poses", write_poses, POSE_COLUMNS)):
        path = tmp_path / f"{kind}.csv"
        write(trj, path, rate)
        text = path.read_text()
        body = text[text.index(",".join(header) + "\n"):]
        expected = io.StringIO()
        out = csv.writer(expected, lineterminator="\n")
        out.writerow(header)
        out.writerows(_reference_rows(trj, rate, kind))
        assert body == expected.getvalue(), kind
    if rate is None:
        assert ",-0.0000,-0.0000,0.0000," in (tmp_path / "csv.csv").read_text()


@pytest.mark.parametrize("platform", ["[" * 100_000, "[1, 2, 3]", '{"base_radius_m": -1}', '"text"'])
def test_a_forged_platform_record_is_no_geometry_not_a_traceback(platform):
    """The platform a recording says it was planned for is read from its metadata: forged, it is ignored."""
    from types import SimpleNamespace

    from tracker.record.export import recorded_geometry

    assert recorded_geometry(SimpleNamespace(metadata={"inputs": {"platform": platform}})) is None
