"""save()/load(): the `forcefield fuse` format, bit for bit, written atomically."""

import json

import numpy as np
import pytest

import forcefield as ff
from conftest import FRAMES, POINTS_W, make_volume


def test_save_load_round_trips_bit_for_bit(engine, fused, tmp_path):
    fused.save(tmp_path / "a")
    loaded = ff.Volume.load(engine, tmp_path / "a")
    loaded.save(tmp_path / "b")
    for name in ["tsdf.npy", "weight.npy"]:
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes(), name
    assert json.loads((tmp_path / "a" / "volume.json").read_text()) == json.loads(
        (tmp_path / "b" / "volume.json").read_text())
    assert loaded.frames_integrated == fused.frames_integrated == FRAMES
    assert loaded.config == fused.config
    assert np.array_equal(loaded.tsdf(), fused.tsdf()) and np.array_equal(loaded.weight(), fused.weight())
    assert np.array_equal(loaded.forces(POINTS_W), fused.forces(POINTS_W))
    # numpy reads what save wrote, as the format promises.
    assert np.array_equal(np.load(tmp_path / "a" / "tsdf.npy"), fused.tsdf())


def test_save_replaces_its_previous_output_and_refuses_a_foreign_folder(engine, fused, tmp_path):
    volume = make_volume(engine)
    volume.save(tmp_path / "out")
    fused.save(tmp_path / "out")  # a previous forcefield output is replaced in one step
    assert ff.Volume.load(engine, tmp_path / "out").frames_integrated == FRAMES
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")], "no staging folder is left behind"
    foreign = tmp_path / "mine"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("my own file")
    with pytest.raises(ff.IoError) as info:
        fused.save(foreign)
    assert isinstance(info.value, OSError) and "mine" in str(info.value)
    assert [p.name for p in foreign.iterdir()] == ["notes.txt"] and (foreign / "notes.txt").read_text() == "my own file"


def test_load_of_a_broken_folder_is_a_dataset_error(engine, fused, tmp_path):
    with pytest.raises(ff.DatasetError) as info:
        ff.Volume.load(engine, tmp_path / "missing")
    assert isinstance(info.value, ValueError)
    fused.save(tmp_path / "v")
    weight = tmp_path / "v" / "weight.npy"
    weight.write_bytes(weight.read_bytes()[:-8])  # cut short: its size no longer matches volume.json
    with pytest.raises(ff.DatasetError, match="weight.npy"):
        ff.Volume.load(engine, tmp_path / "v")


def test_reset_clears_voxels_and_frames(engine, dataset):
    volume = make_volume(engine)
    with pytest.raises(ff.InvalidArgumentError, match="camera_id"):
        volume.integrate(dataset["depth"][0], dataset["K"], dataset["T_W_C"][0], camera_id=-2)
    assert volume.frames_integrated == 0
    volume.integrate(dataset["depth"][0], dataset["K"], dataset["T_W_C"][0], frame_id=7, stamp_ns=123, camera_id=3)
    assert volume.frames_integrated == 1
    assert volume.map_state["frame_id"] == 7 and volume.map_state["stamp_ns"] == 123
    assert volume.map_state["camera_id"] == 3
    assert (volume.weight() > 0).any()
    volume.reset()
    assert volume.frames_integrated == 0 and not (volume.weight() > 0).any()
    assert np.all(volume.tsdf() == np.float32(volume.config["truncation_m"]))


def test_read_box_and_write_box(engine, fused):
    volume = make_volume(engine)
    tsdf, weight = fused.read((10, 20, 30), (8, 9, 10))
    assert tsdf.shape == weight.shape == (8, 9, 10)
    np.testing.assert_array_equal(tsdf, fused.tsdf()[10:18, 20:29, 30:40])
    volume.write(tsdf, weight, origin=(1, 2, 3))
    t2, w2 = volume.read((1, 2, 3), (8, 9, 10))
    assert np.array_equal(t2, tsdf) and np.array_equal(w2, weight)
    # The arrays share the read's memory (no copy) and are writable NumPy arrays of their own.
    assert tsdf.base is not None and tsdf.flags["C_CONTIGUOUS"]
