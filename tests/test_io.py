import h5py
import numpy as np
import pytest

from postproc.testing import random_frame
from postproc.io import open_run
from postproc.cg import DepthProfile
from screenlib import schema

SPECIES = [{"name": "small", "radius": 0.86e-3, "density": 2500.0},
           {"name": "large", "radius": 1.43e-3, "density": 2500.0}]


def _write(path, n_frames=3, axes=None, origin=None, cell=(0, 0, 0)):
    P, C = random_frame(40, box=(0.01, 0.01, 0.01))
    with schema.RunWriter(path, config={"a": 1}, dt=1e-5, species=SPECIES, screen_axes=axes,
                          screen_origin=origin, cell=cell) as w:
        for i in range(n_frames):
            w.write_frame(0.1 * i, 1000 * i, P, C)
    return P, C


def test_open_run_metadata_and_lazy_window(tmp_path):
    p = tmp_path / "run.h5"
    P, C = _write(p, 5)
    with open_run(p) as run:
        assert run.n_frames == 5 and run.config == {"a": 1}
        assert run.species["name"] == ["small", "large"]
        frames = list(run.frames(t0=0.1, t1=0.31))
        assert [f.index for f in frames] == [1, 2, 3]
        assert frames[0].time == pytest.approx(0.1) and frames[0].iteration == 1000
        assert np.allclose(frames[0].particles["pos"], P["pos"])
        assert set(frames[0].contacts) >= {"id1", "id2", "force", "branch1", "branch2"}
        with pytest.raises(ValueError, match="t1"):
            list(run.frames(t0=1, t1=0))


def test_refuses_broken_file_naming_the_problem(tmp_path):
    p = tmp_path / "bad.h5"
    _write(p, 1)
    with h5py.File(p, "a") as f:
        del f.attrs["gravity"]
    with pytest.raises(schema.SchemaError, match="gravity"):
        open_run(p)


def test_incomplete_last_frame_warns_and_is_skipped(tmp_path):
    p = tmp_path / "killed.h5"
    _write(p, 3)
    with h5py.File(p, "a") as f:
        f["frames"]["000002"].attrs["complete"] = 0
    with pytest.warns(RuntimeWarning, match="000002"):
        run = open_run(p)
    assert run.n_frames == 2
    run.close()


def test_to_screen_rotates_into_screen_axes(tmp_path):
    th = np.radians(20)
    axes = np.array([[np.cos(th), 0, -np.sin(th)], [0, 1, 0], [np.sin(th), 0, np.cos(th)]])
    origin = np.array([0.01, 0.0, 0.002])
    p = tmp_path / "tilt.h5"
    P, C = _write(p, 1, axes=axes, origin=origin, cell=(0, 0.01, 0))
    with open_run(p) as run:
        fr = run.frame(0)
        s = fr.to_screen()
    assert np.allclose(s.particles["pos"][:, 2], (P["pos"] - origin) @ axes[2])
    assert np.allclose(s.particles["pos"][:, 0], (P["pos"] - origin) @ axes[0])
    assert np.allclose(np.linalg.norm(s.contacts["force"], axis=1), np.linalg.norm(C["force"], axis=1))
    assert np.allclose(s.cell, [0, 0.01, 0])
    assert np.allclose(s.gravity, axes @ fr.gravity)
    # a view accepts the frame directly (screen coordinates, periodic width)
    prof = DepthProfile(np.linspace(0, 0.01, 5), width=2e-3).compute(fr)
    assert np.all(prof.fields.density >= 0)
