"""The LIGGGHTS engine: the scene of screenlib.scene_spec run by LIGGGHTS 3.8 (Debian
`libliggghts3`), driven in-process through its LAMMPS-style C library with ctypes.

    lib.py      the C library (open, command, per-atom arrays, computes), no LIGGGHTS logic
    mesh.py     the screen as triangles and ASCII STL (plate layouts of screenlib.geometry)
    session.py  the run: build the scene, feed, tick (removal, passage, guard), export through
                schema.RunWriter, checkpoints (LIGGGHTS restart files) and resume

Runs in the engine child (Debian's /usr/bin/python3): standard library, numpy, h5py only.
"""
