"""The module against the program: a dataset fused from Python equals `forcefield fuse` voxel for
voxel, and Volume.forces / Volume.wrench equal `forcefield query` on the saved volume."""

import csv

import numpy as np
import pytest

import forcefield as ff
from conftest import (FRAMES, MIN_CORNER_M, POINTS_W, RESOLUTION, TRUNCATION_M, corner_text, fuse_python,
                      make_volume, run_cli)

# query prints 9 significant digits (out.precision(9)): a value read back from its CSV differs from
# the double it printed by at most half a unit in the 9th digit, 5e-9 relative; values near zero
# (a force component of 1e-12 1/m) are compared with an absolute floor far below any physical use.
CSV_RELATIVE_TOLERANCE = 5e-9
CSV_ABSOLUTE_TOLERANCE = 1e-12


def fuse_cli(dataset_dir, out_dir, merge, storage="float32", extra=()):
    args = ["fuse", "--dataset", dataset_dir, "--out", out_dir, "--resolution", RESOLUTION, "--min-corner-m",
            corner_text(), "--truncation-m", TRUNCATION_M, "--merge", merge, "--storage", storage, "--validate",
            *extra]
    if merge == "exp":
        args += ["--exp-n", 3]
    run_cli(*args)
    return np.load(out_dir / "tsdf.npy"), np.load(out_dir / "weight.npy")


@pytest.mark.parametrize("merge,storage", [("average", "float32"), ("minimum", "float32"), ("exp", "float32"),
                                           ("exp", "compact16")])
def test_python_fusion_equals_fuse_voxel_for_voxel(engine, dataset, dataset_dir, tmp_path, merge, storage):
    tsdf_cli, weight_cli = fuse_cli(dataset_dir, tmp_path / "cli", merge, storage)
    volume = fuse_python(engine, dataset, merge=merge, storage=storage)
    tsdf, weight = volume.read()
    assert volume.frames_integrated == FRAMES
    assert tsdf.shape == (RESOLUTION,) * 3 and tsdf.dtype == np.float32
    assert (weight > 0).mean() > 0.1, "the scene must be seen for the comparison to mean anything"
    # Bit for bit: the same floats (NaN never occurs: unobserved voxels hold mu).
    assert np.array_equal(tsdf.view(np.uint32), tsdf_cli.view(np.uint32))
    assert np.array_equal(weight.view(np.uint32), weight_cli.view(np.uint32))


def test_paper_literal_merge_readings_equal_fuse(engine, dataset, dataset_dir, tmp_path):
    """eq. 5 as printed and eq. 3's w0 = 1 (docs/paper_literal.md) from Python equal fuse's options, bit for
    bit, and differ from the default reading (the switch does something); the config reports them."""
    tsdf_cli, weight_cli = fuse_cli(dataset_dir, tmp_path / "cli", "exp",
                                    extra=["--exp-weight", "as-printed", "--first-weight-one"])
    volume = fuse_python(engine, dataset, merge="exp", exp_weight="as-printed", first_weight_one=True)
    tsdf, weight = volume.read()
    assert np.array_equal(tsdf.view(np.uint32), tsdf_cli.view(np.uint32))
    assert np.array_equal(weight.view(np.uint32), weight_cli.view(np.uint32))
    assert volume.config["exp_weight"] == "as-printed" and volume.config["first_weight_one"] is True
    default = fuse_python(engine, dataset, merge="exp")
    assert not np.array_equal(default.weight(), weight)
    with pytest.raises(ValueError, match="^exp_weight"):
        make_volume(engine, exp_weight="literal")


@pytest.mark.parametrize("merge", ["average", "minimum", "exp"])
def test_forgetting_equals_fuse_and_rate_zero_is_off(engine, dataset, dataset_dir, tmp_path, merge):
    """Forgetting (docs/merging.md) from Python equals fuse's --forget-rate, bit for bit; rate 0 is the
    volume without forgetting; bad values raise ValueError naming the argument."""
    tsdf_cli, weight_cli = fuse_cli(dataset_dir, tmp_path / "cli", merge,
                                    extra=["--forget-rate", 0.5, "--forget-threshold-mu", 0.5])
    volume = fuse_python(engine, dataset, merge=merge, forget_rate=0.5, forget_threshold_mu=0.5)
    tsdf, weight = volume.read()
    assert np.array_equal(tsdf.view(np.uint32), tsdf_cli.view(np.uint32))
    assert np.array_equal(weight.view(np.uint32), weight_cli.view(np.uint32))
    off = fuse_python(engine, dataset, merge=merge, forget_rate=0.0, forget_threshold_mu=0.5)
    plain = fuse_python(engine, dataset, merge=merge)
    assert np.array_equal(off.tsdf().view(np.uint32), plain.tsdf().view(np.uint32))
    for bad in (dict(forget_rate=1.0), dict(forget_rate=-0.1), dict(forget_threshold_mu=2.0),
                dict(forget_came="never")):
        with pytest.raises(ValueError, match="^" + next(iter(bad))):
            volume.integrate(dataset["depth"][0], dataset["K"], dataset["T_W_C"][0], **bad)
    assert volume.frames_integrated == FRAMES, "a refused frame changes nothing"


def test_forget_came_always_equals_fuse_and_differs_from_seen_through(engine, dataset, dataset_dir, tmp_path):
    """forget_came='always' (docs/merging.md, "Forgetting") equals fuse's --forget-came always bit for
    bit, and is not the default rule's volume (the keyword reaches the engine)."""
    tsdf_cli, weight_cli = fuse_cli(dataset_dir, tmp_path / "cli", "exp",
                                    extra=["--forget-rate", 0.5, "--forget-came", "always"])
    always = fuse_python(engine, dataset, merge="exp", forget_rate=0.5, forget_came="always")
    tsdf, weight = always.read()
    assert np.array_equal(tsdf.view(np.uint32), tsdf_cli.view(np.uint32))
    assert np.array_equal(weight.view(np.uint32), weight_cli.view(np.uint32))
    seen_through = fuse_python(engine, dataset, merge="exp", forget_rate=0.5)
    assert not np.array_equal(seen_through.weight().view(np.uint32), weight.view(np.uint32))


def test_uint16_depth_with_scale_equals_metres(engine, dataset, dataset_dir, fused):
    """The uint16 path (raw PNG values + depth_scale, decoded here by Pillow, not by forcefield)
    gives the same volume as float32 metres."""
    PIL = pytest.importorskip("PIL.Image")
    paths = [line.split()[1] for line in (dataset_dir / "depth.txt").read_text().splitlines()
             if line.strip() and not line.startswith("#")]
    volume = make_volume(engine, merge="exp")
    for path, T_W_C in zip(paths, dataset["T_W_C"]):
        raw = np.array(PIL.open(dataset_dir / path), dtype=np.uint16)
        volume.integrate(raw, dataset["K"], T_W_C, depth_scale=dataset["depth_scale"],
                         min_depth_m=dataset["min_depth_m"], max_depth_m=dataset["max_depth_m"])
    assert np.array_equal(volume.tsdf(), fused.tsdf())
    assert np.array_equal(volume.weight(), fused.weight())


def read_query_csv(path):
    rows, wrench = [], None
    with open(path) as f:
        for line in f:
            if line.startswith("# wrench_R"):
                wrench = [float(v) for v in line.split(":", 1)[1].split(",")]
        f.seek(0)
        rows = list(csv.DictReader(line for line in f if not line.startswith("#")))
    return rows, wrench


@pytest.mark.parametrize("backend,options", [
    ("auto", {}),
    ("host", {"n": 5, "step": 1, "fill": "nearest", "clamp": "hard", "distance": "nearest"}),
    ("device", {"n": 7, "step": 2, "sigma": 1.5, "min_observed": 0.3, "f_max": 50.0, "truncated_unobserved": True}),
    ("host", {"clamp": "hard", "distance": "nearest", "fill": "nearest", "truncated_unobserved": True,
              "inside": "as-printed", "wrench_mean": "all"}),  # the paper-literal force readings
])
def test_forces_equal_query_on_the_saved_volume(engine, fused, tmp_path, backend, options):
    fused.save(tmp_path / "volume")
    points_csv = tmp_path / "points.csv"
    np.savetxt(points_csv, POINTS_W, delimiter=",", header="x,y,z", comments="", fmt="%.17g")
    cli_flags = {"n": "--n", "step": "--step", "sigma": "--sigma", "min_observed": "--min-observed",
                 "f_max": "--f-max", "clamp": "--clamp", "distance": "--distance", "fill": "--fill",
                 "inside": "--inside", "wrench_mean": "--wrench-mean"}
    args = ["query", "--volume", tmp_path / "volume", "--points", points_csv, "--out", tmp_path / "forces.csv",
            "--backend", backend, "--validate"]
    for key, value in options.items():
        if key == "truncated_unobserved":
            args.append("--truncated-unobserved")
        else:
            args += [cli_flags[key], value]
    run_cli(*args)
    rows, wrench_cli = read_query_csv(tmp_path / "forces.csv")

    force_options = {k: v for k, v in options.items() if k != "wrench_mean"}  # wrench() only
    ours = fused.forces(POINTS_W, backend=backend, **force_options)
    assert ours.dtype == ff.FORCE_ROW_DTYPE and len(ours) == len(rows) == len(POINTS_W)
    statuses = set()
    for mine, theirs in zip(ours, rows):
        for column in ["x", "y", "z", "fx", "fy", "fz", "d", "gx", "gy", "gz", "observed_fraction"]:
            assert float(mine[column]) == pytest.approx(float(theirs[column]), rel=CSV_RELATIVE_TOLERANCE,
                                                        abs=CSV_ABSOLUTE_TOLERANCE), column
        assert int(mine["filled"]) == int(theirs["filled"])
        assert ff.status_names(int(mine["status"])) == theirs["status"]
        statuses.add(theirs["status"])
    assert "ok" in statuses and "outside_volume" in statuses, statuses

    force_R, torque_R, rows_w = fused.wrench(POINTS_W, np.eye(4), 100.0, backend=backend, **options)
    np.testing.assert_allclose(force_R, wrench_cli[0:3], rtol=CSV_RELATIVE_TOLERANCE, atol=CSV_ABSOLUTE_TOLERANCE)
    np.testing.assert_allclose(torque_R, wrench_cli[3:6], rtol=CSV_RELATIVE_TOLERANCE, atol=CSV_ABSOLUTE_TOLERANCE)
    result = fused.wrench(POINTS_W, backend=backend, **options)
    assert result.n_cp == int(wrench_cli[6]) and result.scale == pytest.approx(wrench_cli[7], rel=1e-8)
    assert np.array_equal(rows_w, ours)
    assert result.map_state["frames"] == FRAMES


def test_wrench_about_a_reference_pose_equals_query(engine, fused, tmp_path):
    """T_W_R other than the identity: the wrench is expressed in R (eq. 16–18), as query's --ref-pose."""
    fused.save(tmp_path / "volume")
    points_csv = tmp_path / "points.csv"
    np.savetxt(points_csv, POINTS_W[:4], delimiter=",", fmt="%.17g")
    # A rotation of 90° about z (quaternion (0, 0, sin 45°, cos 45°)) and a translation.
    s = np.sqrt(0.5)
    run_cli("query", "--volume", tmp_path / "volume", "--points", points_csv, "--out", tmp_path / "f.csv",
            "--ref-pose", f"0.1,-0.2,0.3,0,0,{s!r},{s!r}", "--wrench-max", 5)
    _, wrench_cli = read_query_csv(tmp_path / "f.csv")
    T_W_R = np.eye(4)
    T_W_R[:3, :3] = [[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]
    T_W_R[:3, 3] = [0.1, -0.2, 0.3]
    result = fused.wrench(POINTS_W[:4], T_W_R, 5.0)
    np.testing.assert_allclose(result.force_R, wrench_cli[0:3], rtol=1e-7, atol=1e-9)
    np.testing.assert_allclose(result.torque_R, wrench_cli[3:6], rtol=1e-7, atol=1e-9)
    assert result.scale < 1.0, "wrench_max = 5 must clamp this wrench for the test to check the clamp"
    assert result.scale == pytest.approx(wrench_cli[7], rel=1e-7)


def test_fuse_output_loads_into_python(engine, dataset_dir, tmp_path):
    tsdf_cli, weight_cli = fuse_cli(dataset_dir, tmp_path / "cli", "minimum")
    volume = ff.Volume.load(engine, tmp_path / "cli")
    assert volume.frames_integrated == FRAMES
    assert volume.config["merge"] == "minimum" and volume.config["dims"] == (RESOLUTION,) * 3
    assert volume.config["min_corner_m"] == pytest.approx(MIN_CORNER_M, abs=0)
    assert np.array_equal(volume.tsdf(), tsdf_cli) and np.array_equal(volume.weight(), weight_cli)
