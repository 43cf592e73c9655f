"""The HDF5 contract: a writer/validator round trip and one rejection per kind of violation."""
import h5py
import numpy as np
import pytest

from postproc import testing
from screenlib import schema

SPECIES = [{"name": "small", "radius": 1.5e-3, "density": 2678.0},
           {"name": "large", "radius": 2.5e-3, "density": 2678.0}]


def make_run(path, n_frames=3):
    """5 spheres of two species, 4 screen contacts per frame, 1 passage row (postproc.testing)."""
    return testing.make_run(path, "strip", bed=(5, 1, 1), n_frames=n_frames, times=0.01 * (np.arange(n_frames) + 1),
                            config={"a": 1}, species=SPECIES, split="alternate", wall_contacts=4, fed=(3, 2),
                            passage=[(0.005, 0.1, 0.0, 1, 0)], periodic=(False, False))


def test_round_trip_validates(tmp_path):
    s = schema.validate(make_run(tmp_path / "r.h5"))
    assert s == {"n_frames": 3, "n_passage": 1, "status": "finished", "incomplete": False}
    assert schema.read_config(tmp_path / "r.h5") == {"a": 1}


def test_writer_refuses_overwrite(tmp_path):
    make_run(tmp_path / "r.h5")
    with pytest.raises(FileExistsError):
        schema.RunWriter(tmp_path / "r.h5", dt=1e-6, species=SPECIES)


def test_writer_checks_shapes_before_writing(tmp_path):
    with schema.RunWriter(tmp_path / "r.h5", dt=1e-6, species=SPECIES) as w:
        p = schema.empty_particles(3)
        p["pos"] = np.zeros((3, 2))
        with pytest.raises(schema.SchemaError, match="particles/pos"):
            w.write_frame(0.0, 0, p, schema.empty_contacts(0))
        assert len(w.f["frames"]) == 0


@pytest.mark.parametrize("mutate, message", [
    (lambda f: f.attrs.__setitem__("schema", "screenflow/0"), "'schema' is 'screenflow/0'"),
    (lambda f: f.attrs.__delitem__("dt"), "'dt' is missing"),
    (lambda f: f.attrs.__setitem__("screen_axes", np.eye(2)), "'screen_axes': shape"),
    (lambda f: f.__delitem__("frames/000001/particles/vel"), "frames/000001/particles: missing dataset 'vel'"),
    (lambda f: f.__delitem__("frames/000002/contacts/branch1"), "contacts: missing dataset 'branch1'"),
    (lambda f: (f.__delitem__("frames/000000/particles/pos"),
                f.create_dataset("frames/000000/particles/pos", data=np.zeros((5, 2)))), "particles/pos: shape"),
    (lambda f: (f.__delitem__("frames/000000/particles/mass"),
                f.create_dataset("frames/000000/particles/mass", data=np.zeros(4))), "particles/mass: length 4"),
    (lambda f: f["frames/000002"].attrs.__setitem__("time", 0.0), "does not increase"),
    (lambda f: f["frames/000002"].attrs.__setitem__("complete", 0), "incomplete frame"),
    (lambda f: f.__delitem__("passage"), "/passage is missing"),
    (lambda f: f.__delitem__("frames/000000/screen/velocity"), "screen: missing dataset 'velocity'"),
])
def test_validate_names_the_violation(tmp_path, mutate, message):
    path = make_run(tmp_path / "r.h5")
    with h5py.File(path, "a") as f:
        mutate(f)
    with pytest.raises(schema.SchemaError) as e:
        schema.validate(path)
    assert message in str(e.value)


def test_incomplete_last_frame_allowed_on_request(tmp_path):
    path = make_run(tmp_path / "r.h5")
    with h5py.File(path, "a") as f:
        f["frames/000002"].attrs["complete"] = 0
    s = schema.validate(path, allow_incomplete_last=True)
    assert s["n_frames"] == 2 and s["incomplete"]


def test_append_mode_drops_incomplete_frame_and_continues(tmp_path):
    path = make_run(tmp_path / "r.h5")
    with h5py.File(path, "a") as f:
        f["frames/000002"].attrs["complete"] = 0
    with schema.RunWriter(path, mode="a") as w:
        assert w.next_index == 2
        w.write_frame(0.05, 500, schema.empty_particles(0), schema.empty_contacts(0))
    assert schema.validate(path)["n_frames"] == 3


def test_not_hdf5(tmp_path):
    p = tmp_path / "junk.h5"
    p.write_bytes(b"not hdf5 at all")
    with pytest.raises(schema.SchemaError, match="not a readable HDF5 file"):
        schema.validate(p)
