"""Can YADE's MPI module (yade.mpy) carry our scene?  Minimal reproductions, one case per run.

    python3 benchmarks/mpi_probe.py                       # driver: every case, one table (stdout)
    mpirun --allow-run-as-root --oversubscribe -np 3 /usr/bin/python3 -s benchmarks/mpi_probe.py CASE
    /usr/bin/python3 -s benchmarks/mpi_probe.py CASE --threads T    # the same case without MPI

Cases (module-mode YADE on /usr/bin/python3, Debian's yade 2023.02a + python3-mpi4py):
  spheres  480 spheres on a fixed box split along x in 2 subdomains (mpy's own use case)
  noverlet the same with the collider's default verletDist (no sphere on the master rank)
  insert   spheres plus a PyRunner that inserts one sphere every 50 steps (as our feed does)
  screen   examples/full_screen_reference.toml (moving plate) + a 2000-bead initial bed split along x, our engines
           (the plate's motion, the feed/guard tick inserting beads, the export hook)
mpy's rank 0 is the master (walls, no spheres), ranks 1..N-1 hold the spheres: "2 subdomains
along x" is -np 3.  Each case prints one line "RESULT case ranks threads status steps/s detail".
The driver runs every case under `nice -n 15` with a timeout (a hang is a result too).
"""
import os
import subprocess
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
STEPS = 400


def yade_mod(threads):
    sys.path.insert(0, ROOT)
    from screenlib.yadeenv import import_yade
    return import_yade(threads=threads)


def spheres_scene(yade, verlet=True, n_sub=1):
    from yade import O, utils
    from yade.wrapper import (Bo1_Box_Aabb, Bo1_Sphere_Aabb, ForceResetter, FrictMat, Ig2_Box_Sphere_ScGeom,
                              Ig2_Sphere_Sphere_ScGeom, InsertionSortCollider, InteractionLoop,
                              Ip2_FrictMat_FrictMat_FrictPhys, Law2_ScGeom_FrictPhys_CundallStrack,
                              NewtonIntegrator)
    O.reset()
    O.materials.append(FrictMat(young=1e7, poisson=0.3, frictionAngle=0.5, density=2500))
    O.bodies.append(utils.box((0.5, 0.05, -0.01), (0.5, 0.05, 0.01), fixed=True))   # master's wall
    for i in range(40):
        for j in range(4):
            for k in range(3):
                b = O.bodies.append(utils.sphere((0.0125 + 0.025 * i, 0.0125 + 0.025 * j, 0.011 + 0.0205 * k), 0.01))
                O.bodies[b].subdomain = 1 + int(n_sub * i / 40) if n_sub > 0 else 0
    kw = dict(verletDist=0.005, targetInterv=0) if verlet else {}
    O.engines = [ForceResetter(), InsertionSortCollider([Bo1_Sphere_Aabb(), Bo1_Box_Aabb()], label="collider", **kw),
                 InteractionLoop([Ig2_Sphere_Sphere_ScGeom(), Ig2_Box_Sphere_ScGeom()],
                                 [Ip2_FrictMat_FrictMat_FrictPhys()], [Law2_ScGeom_FrictPhys_CundallStrack()]),
                 NewtonIntegrator(gravity=(0, 0, -9.81), damping=0.2, label="newton")]
    O.dt = 2e-5
    return O


def insert_one():
    """The feed's pattern: a new sphere appended while the run goes on."""
    from yade import O, utils
    x = 0.0125 + 0.025 * ((O.iter // 50) % 40)
    O.bodies.append(utils.sphere((x, 0.05, 0.09), 0.008))


def run_case(case, threads):
    yade = yade_mod(threads)
    mpi = "OMPI_COMM_WORLD_SIZE" in os.environ
    mp = None
    if mpi:
        from yade import mpy as mp
        mp.configure()
        mp.TIMEOUT = 60
        mp.VERBOSE_OUTPUT = "--verbose" in sys.argv
    nsub = (mp.numThreads - 1) if mpi else 0
    rank = mp.rank if mpi else 0
    from yade import O
    detail = ""
    if case in ("spheres", "noverlet", "insert"):
        O = spheres_scene(yade, verlet=(case != "noverlet"), n_sub=nsub)
        if case == "insert":
            from yade.wrapper import PyRunner
            O.engines = O.engines + [PyRunner(iterPeriod=50, command="import __main__; __main__.insert_one()")]
        n0 = len([b for b in O.bodies if b is not None])
        steps = STEPS
    elif case == "screen":
        from screenlib import config as C
        from screenlib import scene
        cfg = C.load(os.path.join(ROOT, "examples", "full_screen_reference.toml"),
                     {"feed.initial_particles": "2000", "time.duration_s": "0.2", "export.every_s": "0.002"})
        out = os.path.join(os.environ.get("TMPDIR", "/tmp"), "mpi_probe_r%d_%d" % (rank, os.getpid()))
        os.makedirs(out, exist_ok=True)
        sess = scene.build(cfg, os.path.join(out, "full_screen.h5"), yade, quiet=True)
        sess.export()
        xs = [b.state.pos[0] for b in O.bodies if b.shape.__class__.__name__ == "Sphere"]
        if mpi:
            x0, x1 = min(xs), max(xs)
            for b in O.bodies:
                if b.shape.__class__.__name__ == "Sphere":
                    b.subdomain = 1 + min(nsub - 1, int(nsub * (b.state.pos[0] - x0) / (x1 - x0 + 1e-12)))
        n0 = len(xs)
        steps = STEPS
    else:
        raise SystemExit("unknown case %r" % case)
    t = time.time()
    if mpi:
        mp.mpirun(1)          # split + first collision outside the timing (as yade's examples do)
        t = time.time()
        mp.mpirun(steps, withMerge=True)
    else:
        O.run(steps, True)
    wall = time.time() - t
    if rank == 0:
        spheres = [b for b in O.bodies if b is not None and b.shape.__class__.__name__ == "Sphere"]
        zs = [b.state.pos[2] for b in spheres]
        detail = "%d spheres at start, %d after (merged on rank 0), mean z %.5f m" % (
            n0, len(spheres), sum(zs) / max(1, len(zs)))
        if case == "screen":
            st = sess.state
            detail += ", fed %s passed %s, mass balance %s" % (st.fed, st.passed, sess.mass_balance())
        print("RESULT %s %d %d ok %.0f %s" % (case, mp.numThreads if mpi else 1, threads, steps / wall, detail),
              flush=True)
    if mpi:
        mp.MPI.COMM_WORLD.Barrier()


def driver(timeout=300):
    rows = []
    for case in ("spheres", "noverlet", "insert", "screen"):
        for ranks, threads in ((1, 1), (1, 2), (3, 1)):
            if case == "noverlet" and ranks == 1:
                continue
            cmd = [sys.executable if sys.executable.startswith("/usr/bin") else "/usr/bin/python3", "-s",
                   os.path.abspath(__file__), case, "--threads", str(threads)]
            if ranks > 1:
                cmd = ["mpirun", "--allow-run-as-root", "--oversubscribe", "-np", str(ranks)] + cmd
            env = dict(os.environ, OMP_NUM_THREADS=str(threads))
            t = time.time()
            try:
                p = subprocess.run(["nice", "-n", "15"] + cmd, capture_output=True, text=True, timeout=timeout, env=env)
                res = [ln for ln in p.stdout.splitlines() if ln.startswith("RESULT")]
                if res:
                    line = res[-1][7:]
                else:
                    err = [ln for ln in (p.stderr + p.stdout).splitlines() if ln.strip()]
                    line = "%s %d %d FAILED(exit %d) - %s" % (case, ranks, threads, p.returncode,
                                                               " | ".join(err[-3:])[:400])
            except subprocess.TimeoutExpired:
                line = "%s %d %d HANG - no result in %d s" % (case, ranks, threads, timeout)
            rows.append(line)
            print(line, "(%.0f s wall)" % (time.time() - t), flush=True)
    return rows


if __name__ == "__main__":
    args = sys.argv[1:]
    if not args:
        driver()
    else:
        th = int(args[args.index("--threads") + 1]) if "--threads" in args else 1
        if "--steps" in args:
            STEPS = int(args[args.index("--steps") + 1])
        run_case(args[0], th)
