"""The screenflow application: the parent-side programs a user starts (venv Python).

    cli       the `screenflow` command and its command table (COMMANDS)
    launcher  starts the engine child (system Python, clean environment) on a configuration
    batch     `screenflow batch`: a parameter table's rows as jobs
    backends  where jobs run: the local pool, a Dask scheduler, a Dask LocalCluster, SLURM

The engine child never imports this package (tests/test_layout.py): what it needs is in
screenlib/ (configuration, scene, engines, HDF5 schema).  Post-processing is postproc/.
Importing the package imports nothing.
"""
