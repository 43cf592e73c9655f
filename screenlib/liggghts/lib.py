"""LIGGGHTS's C library (libliggghts.so.3, the LAMMPS library interface) through ctypes.

LIGGGHTS reports an input error by printing "ERROR: ..." to its screen file and exiting the
process (error->all calls exit / MPI_Abort): an error cannot be caught in Python.  So the
scene is validated before it is built (screenlib.config), the screen output goes to a file
(`screen`), and the launcher reads the last ERROR line from it when the child dies.  Passing
"-screen none" crashes LIGGGHTS 3.8 when it reads an STL (meshtrifile writes to the screen).
An error found on one process (error->one: a bad mesh, a lost atom) calls MPI_Abort, which
ends the process before stdio flushes a file: LIGGGHTS writes to a pseudo-terminal instead
(line-buffered, so each line leaves the process when it ends), and a copier process of its own
session (`tty_screen`) appends what arrives to the screen file until the engine is gone.
"""
from __future__ import annotations

import ctypes
import os
import subprocess
import sys

import numpy as np

DEFAULT_LIBRARY = "libliggghts.so.3"


# the copier: pty master (fd argv[1]) -> screen file (argv[2]) until every writer is gone;
# then argv[2] + ".done" says the file is complete
_COPIER = """import os, sys
fd, path = int(sys.argv[1]), sys.argv[2]
with open(path, "ab", buffering=0) as out:
    while True:
        try:
            b = os.read(fd, 65536)
        except OSError:
            break
        if not b:
            break
        out.write(b)
open(path + ".done", "w").close()
"""


def tty_screen(path):
    """The file name LIGGGHTS should write its screen to so that nothing is lost on an abort:
    a pseudo-terminal whose output a copier process appends to `path` (emptied first), or
    `path` itself where no pseudo-terminal can be had."""
    open(path, "wb").close()
    try:
        os.remove(path + ".done")
    except OSError:
        pass
    try:
        import tty
        master, slave = os.openpty()
        tty.setraw(slave)                   # bytes as written: no CR added, no echo
        name = os.ttyname(slave)
        subprocess.Popen([sys.executable or "/usr/bin/python3", "-s", "-c", _COPIER, str(master), path],
                         pass_fds=(master,), start_new_session=True, close_fds=True,
                         stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    except (OSError, ImportError, ValueError):
        return path
    os.close(master)
    _KEEP.append(slave)                     # open until this process ends (then: EOF)
    return name


_KEEP = []


class LiggghtsError(RuntimeError):
    """The library cannot be loaded, or it returned no data where data was expected."""


class MPI:
    """The few MPI calls the driver needs when it runs as N ranks under mpirun (OpenMPI's
    libmpi.so.40 through ctypes: no mpi4py in Debian's system Python): every rank runs the same
    Python, gathers the same global particle arrays (allgather) and so makes the same decisions."""

    def __init__(self, library="libmpi.so.40"):
        self.lib = ctypes.CDLL(library, mode=ctypes.RTLD_GLOBAL)
        flag = ctypes.c_int(0)
        self.lib.MPI_Initialized(ctypes.byref(flag))
        if not flag.value:
            self.lib.MPI_Init(None, None)
        self.comm = ctypes.c_void_p(ctypes.addressof(ctypes.c_char.in_dll(self.lib, "ompi_mpi_comm_world")))
        self.DOUBLE = ctypes.c_void_p(ctypes.addressof(ctypes.c_char.in_dll(self.lib, "ompi_mpi_double")))
        self.INT = ctypes.c_void_p(ctypes.addressof(ctypes.c_char.in_dll(self.lib, "ompi_mpi_int")))
        r, n = ctypes.c_int(0), ctypes.c_int(1)
        self.lib.MPI_Comm_rank(self.comm, ctypes.byref(r))
        self.lib.MPI_Comm_size(self.comm, ctypes.byref(n))
        self.rank, self.size = r.value, n.value

    def allgather_rows(self, a):
        """Rows (n_r, k) of every rank, concatenated in rank order, on every rank."""
        a = np.ascontiguousarray(a, np.float64)
        k = a.shape[1]
        mine = ctypes.c_int(a.size)
        counts = (ctypes.c_int * self.size)()
        self.lib.MPI_Allgather(ctypes.byref(mine), 1, self.INT, counts, 1, self.INT, self.comm)
        displs = (ctypes.c_int * self.size)(*np.concatenate([[0], np.cumsum(list(counts))[:-1]]).astype(int))
        out = np.empty(int(sum(counts)), np.float64)
        self.lib.MPI_Allgatherv(a.ctypes.data_as(ctypes.c_void_p), a.size, self.DOUBLE,
                                out.ctypes.data_as(ctypes.c_void_p), counts, displs, self.DOUBLE, self.comm)
        return out.reshape(-1, k)

    def barrier(self):
        self.lib.MPI_Barrier(self.comm)

    def abort(self, code=1):
        """End every rank (an error on one rank would leave the others waiting in a collective)."""
        self.lib.MPI_Abort(self.comm, int(code))

    def finalize(self):
        flag = ctypes.c_int(0)
        self.lib.MPI_Finalized(ctypes.byref(flag))
        if not flag.value:
            self.lib.MPI_Finalize()


def mpi_size_from_env():
    """The number of ranks mpirun started (1 when not under mpirun)."""
    for k in ("OMPI_COMM_WORLD_SIZE", "PMI_SIZE", "PMIX_SIZE", "SLURM_NTASKS"):
        v = os.environ.get(k)
        if v and v.isdigit():
            return int(v)
    return 1


class Liggghts:
    """One LIGGGHTS instance in this process.  `screen`: file that receives LIGGGHTS's own
    output (errors, warnings, timing breakdowns).  `mpi`: an MPI (above) to run on all its
    ranks (lammps_open on MPI_COMM_WORLD), None for one process (lammps_open_no_mpi)."""

    def __init__(self, screen, library=DEFAULT_LIBRARY, log="none", mpi=None):
        try:
            self.lib = ctypes.CDLL(library, mode=ctypes.RTLD_GLOBAL)
        except OSError as e:
            raise LiggghtsError("cannot load the LIGGGHTS library %s (%s): install Debian's "
                                "libliggghts3 (./setup.sh)" % (library, e)) from None
        L = self.lib
        L.lammps_open_no_mpi.argtypes = [ctypes.c_int, ctypes.POINTER(ctypes.c_char_p),
                                         ctypes.POINTER(ctypes.c_void_p)]
        L.lammps_command.argtypes = [ctypes.c_void_p, ctypes.c_char_p]
        L.lammps_command.restype = ctypes.c_char_p
        L.lammps_extract_atom.argtypes = [ctypes.c_void_p, ctypes.c_char_p]
        L.lammps_extract_atom.restype = ctypes.c_void_p
        L.lammps_extract_global.argtypes = [ctypes.c_void_p, ctypes.c_char_p]
        L.lammps_extract_global.restype = ctypes.c_void_p
        L.lammps_extract_compute.argtypes = [ctypes.c_void_p, ctypes.c_char_p, ctypes.c_int, ctypes.c_int]
        L.lammps_extract_compute.restype = ctypes.c_void_p
        L.lammps_get_natoms.argtypes = [ctypes.c_void_p]
        L.lammps_get_natoms.restype = ctypes.c_int
        L.lammps_close.argtypes = [ctypes.c_void_p]
        self.screen = os.path.abspath(screen)
        self.mpi = mpi
        args = [b"liggghts", b"-log", log.encode(), b"-screen", tty_screen(self.screen).encode()]
        argv = (ctypes.c_char_p * len(args))(*args)
        self.h = ctypes.c_void_p()
        if mpi is None:
            L.lammps_open_no_mpi(len(args), argv, ctypes.byref(self.h))
        else:
            L.lammps_open.argtypes = [ctypes.c_int, ctypes.POINTER(ctypes.c_char_p), ctypes.c_void_p,
                                      ctypes.POINTER(ctypes.c_void_p)]
            L.lammps_open(len(args), argv, mpi.comm, ctypes.byref(self.h))
        self.commands_issued = 0

    # ---- input
    def command(self, line):
        self.commands_issued += 1
        self.lib.lammps_command(self.h, line.encode())

    def commands(self, lines):
        for ln in lines:
            ln = ln.strip()
            if ln and not ln.startswith("#"):
                self.command(ln)

    # ---- output
    def _global_int(self, name):
        p = self.lib.lammps_extract_global(self.h, name.encode())
        if not p:
            raise LiggghtsError("no global %r" % name)
        return ctypes.cast(p, ctypes.POINTER(ctypes.c_int))[0]

    def nlocal(self):
        return self._global_int("nlocal")

    def ntimestep(self):
        p = self.lib.lammps_extract_global(self.h, b"ntimestep")
        return int(ctypes.cast(p, ctypes.POINTER(ctypes.c_int64))[0]) if p else -1

    def atom_vector(self, name, ctype=ctypes.c_double):
        """A per-atom vector (nlocal,) copied to numpy (radius, rmass, tag, type, ...)."""
        n = self.nlocal()
        p = self.lib.lammps_extract_atom(self.h, name.encode())
        if n == 0:
            return np.zeros(0, np.float64 if ctype is ctypes.c_double else np.int64)
        if not p:
            raise LiggghtsError("no per-atom vector %r" % name)
        a = np.ctypeslib.as_array(ctypes.cast(p, ctypes.POINTER(ctype)), shape=(n,))
        return a.astype(np.float64 if ctype is ctypes.c_double else np.int64)

    def atom_array(self, name, cols=3):
        """A per-atom array (nlocal, cols) of doubles (x, v, omega, f) copied to numpy."""
        n = self.nlocal()
        if n == 0:
            return np.zeros((0, cols))
        p = self.lib.lammps_extract_atom(self.h, name.encode())
        if not p:
            raise LiggghtsError("no per-atom array %r" % name)
        rows = ctypes.cast(p, ctypes.POINTER(ctypes.POINTER(ctypes.c_double)))
        # LAMMPS allocates 2-d per-atom arrays contiguously (memory->create): one block
        return np.ctypeslib.as_array(rows[0], shape=(n, cols)).copy()

    def compute_scalar(self, cid):
        p = self.lib.lammps_extract_compute(self.h, cid.encode(), 0, 0)
        if not p:
            raise LiggghtsError("compute %r has no global scalar" % cid)
        return ctypes.cast(p, ctypes.POINTER(ctypes.c_double))[0]

    def compute_local(self, cid, rows, cols):
        """The local array of compute `cid`, its first `rows` rows (the caller knows the row
        count: LIGGGHTS 3.8's library does not return it)."""
        p = self.lib.lammps_extract_compute(self.h, cid.encode(), 2, 2)
        if rows <= 0:
            return np.zeros((0, cols))
        if not p:
            raise LiggghtsError("compute %r has no local array" % cid)
        rp = ctypes.cast(p, ctypes.POINTER(ctypes.POINTER(ctypes.c_double)))
        return np.ctypeslib.as_array(rp[0], shape=(rows, cols)).copy()

    def compute_local_own(self, cid, cols):
        """The rows of local compute `cid` that this process holds (all of them on one rank, this
        rank's share under MPI).  LIGGGHTS 3.8's library returns a local array without its row
        count, and `compute reduce` gives only the count over all ranks; the count of this rank
        is read from the Compute object itself (Compute::size_local_rows, _Layout), after
        checking that the object found is the compute `cid` whose array the library returned."""
        p = self.lib.lammps_extract_compute(self.h, cid.encode(), 2, 2)   # computes it if due
        rows = self._layout().local_rows(cid, p, cols)
        if rows <= 0:
            return np.zeros((0, cols))
        rp = ctypes.cast(p, ctypes.POINTER(ctypes.POINTER(ctypes.c_double)))
        return np.ctypeslib.as_array(rp[0], shape=(rows, cols)).copy()

    def _layout(self):
        if getattr(self, "_lay", None) is None:
            self._lay = _Layout(self.h.value)
        return self._lay

    def close(self):
        if self.h:
            self.lib.lammps_close(self.h)
            self.h = ctypes.c_void_p()


class _Layout:
    """Where LIGGGHTS-PUBLIC 3.8.0 keeps a compute's local row count, from its headers (an LP64
    Itanium C++ ABI, as GCC's on x86-64, tested here): no vtable in LAMMPS; Pointers = vtable,
    lmp and 19 references, 168 bytes; LAMMPS::modify the 11th pointer; Modify::ncompute at 300
    and Modify::compute at 312; Compute::id at 168, array_local at 240, local_flag /
    size_local_rows / size_local_cols at 280 / 284 / 288.  Every step of the walk is checked
    against what the library returns (each object's lmp pointer is the instance, the compute's
    id, its array pointer, its local flag and column count), and the session checks the ranks'
    counts against compute reduce's total: a build with another layout gives a LiggghtsError,
    not a wrong count."""
    LMP_MODIFY = 80
    PTRS_LMP = 8
    MOD_NCOMPUTE, MOD_COMPUTE = 300, 312
    C_ID, C_ARRAY_LOCAL, C_LOCAL_FLAG, C_LOCAL_ROWS, C_LOCAL_COLS = 168, 240, 280, 284, 288

    def __init__(self, handle):
        self.h = int(handle)
        self.found = {}

    @staticmethod
    def _ptr(addr):
        return ctypes.c_void_p.from_address(addr).value or 0

    @staticmethod
    def _int(addr):
        return ctypes.c_int.from_address(addr).value

    def _fail(self, what):
        raise LiggghtsError("this LIGGGHTS build does not have 3.8.0's object layout (%s): the contact "
                            "export on several ranks needs it; run on 1 rank or without contacts" % what)

    def _compute(self, cid):
        if cid in self.found:
            return self.found[cid]
        mod = self._ptr(self.h + self.LMP_MODIFY)
        if not mod or self._ptr(mod + self.PTRS_LMP) != self.h:
            self._fail("LAMMPS::modify")
        n = self._int(mod + self.MOD_NCOMPUTE)
        arr = self._ptr(mod + self.MOD_COMPUTE)
        if not 0 < n < 100000 or not arr:
            self._fail("Modify::compute")
        for k in range(n):
            c = self._ptr(arr + 8 * k)
            if not c or self._ptr(c + self.PTRS_LMP) != self.h:
                self._fail("Modify::compute[%d]" % k)
            name = self._ptr(c + self.C_ID)
            if name and ctypes.string_at(name) == cid.encode():
                self.found[cid] = c
                return c
        raise LiggghtsError("no compute %r" % cid)

    def local_rows(self, cid, array_ptr, cols):
        c = self._compute(cid)
        if self._int(c + self.C_LOCAL_FLAG) != 1 or self._int(c + self.C_LOCAL_COLS) != cols:
            self._fail("Compute::local_flag / size_local_cols of %r" % cid)
        if (self._ptr(c + self.C_ARRAY_LOCAL) or None) != (array_ptr or None):
            self._fail("Compute::array_local of %r" % cid)
        rows = self._int(c + self.C_LOCAL_ROWS)
        if rows < 0 or (rows and not array_ptr):
            self._fail("Compute::size_local_rows of %r" % cid)
        return rows


def version(library=DEFAULT_LIBRARY):
    """The LIGGGHTS version string, e.g. "LIGGGHTS (Version LIGGGHTS-PUBLIC 3.8.0, ...)": from
    the Debian package when dpkg knows it, else from the library's file name."""
    import subprocess
    try:
        out = subprocess.run(["dpkg-query", "-W", "-f=${Version}", "libliggghts3"],
                             capture_output=True, text=True, timeout=10)
        if out.returncode == 0 and out.stdout.strip():
            return "LIGGGHTS-PUBLIC %s (Debian libliggghts3)" % out.stdout.strip()
    except (OSError, subprocess.SubprocessError):
        pass
    return "LIGGGHTS (%s)" % library


def last_error(screen_path):
    """The last "ERROR" line of a LIGGGHTS screen file, or None."""
    try:
        with open(screen_path, errors="replace") as fh:
            lines = fh.read().splitlines()
    except OSError:
        return None
    errs = [ln.strip() for ln in lines if ln.strip().startswith("ERROR")]
    return errs[-1] if errs else None
