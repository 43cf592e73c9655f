"""One run of the screen on LIGGGHTS: the scene of screenlib.scene_spec built as LIGGGHTS input
commands, advanced in segments of guard.check_every_steps steps from Python, exported frame by
frame through schema.RunWriter into the same screenflow/1 file a YADE run writes.

Mapping (docs/engines.md):
* atom type 1 = particles (both sizes: the species is the radius), type 2 = the screen (the
  mesh walls); Young's moduli E = 2 G (1 + nu) per type, restitution, friction and rolling
  friction per type pair (Table 3.1: p-p and p-s; s-s is never in contact).
* `pair_style gran model hertz tangential history` (Hertz-Mindlin, no slip, with LIGGGHTS's
  restitution damping as in EDEM), rolling resistance `rolling_friction cdt` (EDEM's constant
  directional torque) for material.rolling_model = "cdt" and `epsd2` (elastic-plastic spring,
  the nearest to YADE's Mindlin moment) for "mindlin".
* the plate and the walls: two meshes (liggghts/mesh.py) in one `fix wall/gran` (so that one
  `compute wall/gran/local` sees every screen contact); vibration.method "moving": both meshes
  move with `fix move/mesh ... wiggle` (x = a sin(w t) d, as YADE's HarmonicMotionEngine);
  "frame": the meshes stay still and gravity is g(t) = g0 + a w^2 sin(w t) d, evaluated every
  step (equal-style variables).
* the feed: the YADE feeder's own rule (scene_spec.plan_feed: the species by fed volume, random
  non-overlapping places in the feed box, unplaced beads carried over, the run's random
  stream), every guard.check_every_steps steps, added with create_atoms.  LIGGGHTS's own
  factory (fix insert/rate/region) was tried first: it drops the beads it cannot place, and
  with the thesis-depth feed on the strip it fed 22 % short.  The initial bed
  (feed.initial_particles) is placed by geometry.place_spheres too.
* removal, passage rows, the run guard: scene_spec.gone_from_deck / guard_reason, applied every
  segment from Python; a removed bead is moved out of the box and LIGGGHTS drops it (_bury).
* contacts: compute pair/gran/local (ids, force) and wall/gran/local (contact point, ids,
  force); LIGGGHTS's library does not return a local compute's row count, so two
  `compute reduce` (sum and mean of the id column) give it (on several ranks: the count over
  all ranks; each rank's own count is read from the compute, lib.Liggghts.compute_local_own,
  and every rank gathers every row, Session._contact_rows).  Branch vectors and sphere-sphere
  contact points are computed here from the positions (the middle of the overlap, as YADE's
  ScGeom), with the minimum image across periodic axes.
* checkpoints: LIGGGHTS restart files (write_restart: atoms, contact histories, the mesh
  motion's time, the insertion's state) plus the RunState JSON; resume re-issues the input
  after read_restart.
"""
from __future__ import annotations

import json
import math
import os
import re
import time

import numpy as np

from .. import config as C
from .. import geometry as geo
from .. import schema
from .. import timestep as ts
from ..scene_spec import (LARGE, SMALL, GuardStop, RunState, checkpoint_json, config_difference,
                          gone_from_deck, guard_message, guard_reason, layout, plan_feed,
                          reopen_for_resume, species_table, wrap_shift)
from . import lib as L
from . import mesh

PARTICLE_TYPE, SCREEN_TYPE = 1, 2
PAIR_COLS = 6      # compute pair/gran/local id force: tag i, tag j, periodic flag, f (3) on i
WALL_COLS = 12     # compute wall/gran/local pos id force: contact (3), x_i (3), mesh, tri, tag, f (3)


def contact_model(cfg):
    """The granular model keywords of pair_style gran and fix wall/gran (Hertz-Mindlin with
    tangential history; rolling resistance: cdt = EDEM's, epsd2 for YADE's Mindlin moment)."""
    m = cfg.material
    roll = ""
    if max(C.rolling_pairs(m)) > 0:
        roll = " rolling_friction " + ("cdt" if m.rolling_model == "cdt" else "epsd2")
    return "model hertz tangential history" + roll


def model_settings(cfg):
    """limitForce (liggghts.limit_force, off by default): cut the damped normal force at zero.
    LIGGGHTS's (and EDEM's) default lets it pull while a contact unloads (7-16 % of the
    sphere-sphere contacts of a flowing strip at a frame), and its restitution-to-damping map
    assumes so: with the cut, e measured 0.24 sphere-sphere and 0.32 sphere-plate for Table 3.1's
    0.1 and 0.2 (probes.py).  Contact-model settings: after the model keywords of pair_style, at the end of fix
    wall/gran (LIGGGHTS refuses them before its `mesh` keyword)."""
    return " limitForce on" if cfg.liggghts.limit_force else ""


def material_lines(cfg, dt):
    """Table 3.1 as LIGGGHTS input: per-type E = 2 G (1 + nu) and nu (type 1 particles, 2 the
    screen), per-pair restitution, friction and rolling friction, the pair style, the step."""
    m = cfg.material
    Ep = ts.young(m.particle_shear_modulus_pa, m.particle_poisson)
    Es = ts.young(m.screen_shear_modulus_pa, m.screen_poisson)
    out = ["fix m1 all property/global youngsModulus peratomtype %r %r" % (Ep, Es),
           "fix m2 all property/global poissonsRatio peratomtype %r %r" % (m.particle_poisson, m.screen_poisson),
           "fix m3 all property/global coefficientRestitution peratomtypepair 2 %r %r %r %r" % (
               m.restitution_pp, m.restitution_ps, m.restitution_ps, m.restitution_ps),
           "fix m4 all property/global coefficientFriction peratomtypepair 2 %r %r %r %r" % (
               m.friction_pp, m.friction_ps, m.friction_ps, m.friction_ps)]
    rpp, rps = C.rolling_pairs(m)
    if max(rpp, rps) > 0:      # types 1-1, 1-2, 2-1, 2-2 (the screen never touches itself)
        out.append("fix m5 all property/global coefficientRollingFriction peratomtypepair 2 %r %r %r %r" % (
            rpp, rps, rps, rps))
    out += ["pair_style gran %s%s" % (contact_model(cfg), model_settings(cfg)), "pair_coeff * *",
            "timestep %r" % dt]
    return out


class Session:
    """One LIGGGHTS run (build() or resume(), then run())."""

    def __init__(self, cfg, out_path, quiet=False):
        self.cfg, self.out_path, self.quiet = cfg, out_path, quiet
        # time.ranks > 1: this Python runs on every rank under mpirun (screenflow run --ranks N
        # starts it so); each rank gathers the same global arrays and issues the same commands,
        # rank 0 alone writes files
        self.mpi = L.MPI() if cfg.time.ranks > 1 else None
        self.rank = self.mpi.rank if self.mpi else 0
        if self.mpi and self.mpi.size != cfg.time.ranks:
            from ..config import ConfigError
            raise ConfigError("time.ranks = %d but mpirun started %d ranks" % (cfg.time.ranks, self.mpi.size))
        self.dt, self.est = ts.choose_dt(cfg)
        self.lay = layout(cfg)
        self.species = species_table(cfg)
        self.r_split = 0.5 * (self.species[0]["radius"] + self.species[1]["radius"])
        self.state = RunState()
        self.rng = np.random.default_rng(cfg.feed.seed)
        self.g0 = geo.gravity_vector(cfg.screen.inclination_deg)
        v = cfg.vibration
        self.vib_dir = geo.vibration_direction(v.direction, cfg.screen.inclination_deg, v.throw_angle_deg)
        self.omega = 2 * math.pi * v.frequency_hz
        self.v0 = cfg.feed.feed_velocity_m_s * self.g0 / np.linalg.norm(self.g0)
        self.stem = os.path.splitext(out_path)[0]
        self.workdir = self.stem + ".liggghts"
        self.screen_file = os.path.join(self.workdir, "screen.txt")
        self.passage_buf = []
        self.writer = None
        self.lmp = None
        self.step = 0
        self.hook_time = 0.0
        self.tick_time = 0.0
        self.timing = {}           # LIGGGHTS's own breakdown since the last perf row [s]
        self._screen_pos = 0
        self.dead = set()           # tags moved out of the box (_bury), until LIGGGHTS drops them
        self._buried_last = set()
        self._prev = None           # (tag, radius, lab position) at the last tick (_lost)
        self.n_plate = 0
        self.n_walls = 0

    # ---- helpers
    def log(self, msg):
        if not self.quiet and self.rank == 0:
            print(msg, flush=True)

    @property
    def time(self):
        return self.step * self.dt

    def screen_motion(self, t=None):
        v = self.cfg.vibration
        return geo.screen_motion(self.time if t is None else t, v.amplitude_m, v.frequency_hz, self.vib_dir)

    def cmd(self, line):
        self.lmp.command(line)

    # ---- the input
    def _box(self):
        lay, fd = self.lay, self.cfg.feed
        t = self.cfg.screen.bar_m
        margin = 0.02
        a = self.cfg.vibration.amplitude_m
        top = max(lay.feed_hi[2], lay.bed_hi[2], lay.oz + self.cfg.screen.wall_height_m) + margin
        # past the discharge cut: room for a bead leaving the deck at 5 m/s during one tick (a bead
        # at 1.6 m/s crossed the 20 mm margin between two ticks and LIGGGHTS dropped it)
        end = max(margin, 5.0 * self.cfg.guard.check_every_steps * self.dt)
        if lay.kind == "full":
            lo = (lay.ox - t - margin, -t - margin, lay.oz - lay.below_depth - margin)
            hi = (lay.discharge_x + end, lay.plate_width + t + margin, top)
        else:
            lo = (0.0, 0.0, 0.0)
            hi = (lay.cell[0], lay.cell[1], top)
            if not lay.periodic_x:      # open along x: room past the discharge cut
                hi = (max(hi[0], lay.discharge_x + end), hi[1], hi[2])
        del fd, a
        return lo, hi

    def _mesh_files(self):
        cfg, lay = self.cfg, self.lay
        plate = mesh.plate_triangles(cfg, lay)
        walls = mesh.wall_triangles(cfg, lay)
        if self.rank == 0:
            mesh.write_stl(os.path.join(self.workdir, "plate.stl"), plate, "plate")
            if len(walls):
                mesh.write_stl(os.path.join(self.workdir, "walls.stl"), walls, "walls")
        if self.mpi is not None:
            self.mpi.barrier()
        self.n_plate, self.n_walls = len(plate), len(walls)
        tol = cfg.liggghts.curvature_tolerant
        self.curvature = {"plate": mesh.curvature_keyword(plate, tol), "walls": mesh.curvature_keyword(walls, tol)}

    def _model(self):
        return contact_model(self.cfg)

    def input_lines(self, restart=None):
        """The LIGGGHTS input of this scene; restart: a restart file to continue from."""
        cfg, lay, m, fd, v = self.cfg, self.lay, self.cfg.material, self.cfg.feed, self.cfg.vibration
        Ep = ts.young(m.particle_shear_modulus_pa, m.particle_poisson)
        Es = ts.young(m.screen_shear_modulus_pa, m.screen_poisson)
        px = "p" if lay.periodic_x else "f"
        py = "p" if lay.periodic_y else "f"
        lo, hi = self._box()
        out = []
        if restart is None:
            # z shrink-wraps (m): the box grows if a bead flies high, and the neighbour bins
            # cover only the occupied height (the bins' memset and binning were 18 % of a step
            # with the box up to the guard's 0.2 m)
            # sort bins set explicitly: LIGGGHTS derives them from the largest atom, and a scene
            # that starts empty (the feed only) stops at its first run ("bin size = 0.0")
            out += ["atom_style granular", "atom_modify map array sort 1000 %r" % fd.d_large_m, "boundary %s %s %s" % (px, py, "f" if lay.periodic_x else "m"),
                    "newton off", "communicate single vel yes", "units si"]
        # LIGGGHTS refuses E > 1e9 Pa (the steel) and E < 5e6 Pa (softened beads) without these
        flags = (["hard_particles yes"] if max(Ep, Es) > 1e9 else []) + (["soft_particles yes"] if min(Ep, Es) < 5e6 else [])
        if restart is None:
            out += flags
            if cfg.time.ranks > 1:
                # the ranks split the deck across its width: the bed is deep at the feed end and
                # thin at the discharge, so a split along x left one rank with nearly every bead
                # (measured: 2 ranks as slow as 1 on the full screen's first 0.6 s)
                out.append("processors 1 %d 1" % cfg.time.ranks)
            out += ["region domain block %r %r %r %r %r %r units box" % (lo[0], hi[0], lo[1], hi[1], lo[2], hi[2]),
                    "create_box 2 domain"]
        else:
            out += ["read_restart %s" % restart, "newton off", "communicate single vel yes"]   # not in a restart file
            out += flags
        skin = cfg.liggghts.skin_fraction * fd.d_small_m
        out += ["neighbor %r bin" % skin, "neigh_modify delay 0"]
        out += material_lines(cfg, self.dt)
        g = np.asarray(self.g0, float)
        if v.method == "frame" and v.amplitude_m > 0:
            # g(t) = g0 + a w^2 sin(w t) d (eq. 5.3 differentiated twice), t = step * dt
            aw2 = v.amplitude_m * self.omega ** 2
            for k, c in enumerate("xyz"):
                out.append("variable g%s equal %r+%r*sin(%r*step*%r)" % (
                    c, float(g[k]), float(aw2 * self.vib_dir[k]), self.omega, self.dt))
            out += ["variable gm equal sqrt(v_gx*v_gx+v_gy*v_gy+v_gz*v_gz)",
                    "fix grav all gravity v_gm vector v_gx v_gy v_gz"]
        else:
            gn = float(np.linalg.norm(g))
            out.append("fix grav all gravity %r vector %r %r %r" % (gn, *(float(c) / gn for c in g)))
        meshes = ["plate"]
        out.append("fix plate all mesh/surface file %s type %d%s" % (
            os.path.join(self.workdir, "plate.stl"), SCREEN_TYPE, self.curvature["plate"]))
        if self.n_walls:
            out.append("fix walls all mesh/surface file %s type %d%s" % (
                os.path.join(self.workdir, "walls.stl"), SCREEN_TYPE, self.curvature["walls"]))
            meshes.append("walls")
        out.append("fix wall all wall/gran %s mesh n_meshes %d meshes %s%s" % (
            self._model(), len(meshes), " ".join(meshes), model_settings(cfg)))
        if v.method == "moving" and v.amplitude_m > 0:
            A = v.amplitude_m * np.asarray(self.vib_dir, float)
            for k, name in enumerate(meshes):
                out.append("fix mv%d all move/mesh mesh %s wiggle amplitude %r %r %r period %r" % (
                    k, name, float(A[0]), float(A[1]), float(A[2]), 1.0 / v.frequency_hz))
        # the two bead templates, unused for insertion: LIGGGHTS takes the atom types and the
        # largest radius (neighbour cut-off) from them while the scene holds no atom yet
        rho = m.particle_density_kg_m3
        out += ["fix pts0 all particletemplate/sphere 15485863 atom_type %d density constant %r radius constant %r"
                % (PARTICLE_TYPE, rho, self.species[SMALL]["radius"]),
                "fix pts1 all particletemplate/sphere 15485867 atom_type %d density constant %r radius constant %r"
                % (PARTICLE_TYPE, rho, self.species[LARGE]["radius"]),
                "fix pdd all particledistribution/discrete 32452843 2 pts0 0.5 pts1 0.5"]
        out += ["fix integr all nve/sphere",
                "compute pg all pair/gran/local id force",
                "compute wg all wall/gran/local pos id force",
                "compute pgs all reduce sum c_pg[1]", "compute pga all reduce ave c_pg[1]",
                "compute wgs all reduce sum c_wg[9]", "compute wga all reduce ave c_wg[9]",
                "thermo_style custom step atoms ke cpu", "thermo_modify lost ignore norm no",
                "thermo 1000000000"]
        return out

    # ---- build / resume
    def open_engine(self):
        os.makedirs(self.workdir, exist_ok=True)
        self.lmp = L.Liggghts(self.screen_file, library=self.cfg.liggghts.library, mpi=self.mpi)

    def build(self, mode="w"):
        cfg, lay = self.cfg, self.lay
        self.open_engine()
        self._mesh_files()
        self.lmp.commands(self.input_lines())
        if cfg.feed.initial_particles > 0:
            self._initial_bed()
        self.state.rng_state = self.rng.bit_generator.state
        self.writer = _NullWriter() if self.rank else schema.RunWriter(
            self.out_path, config=cfg.to_json(), yade_version="", dt=self.dt, gravity=self.g0,
            screen_origin=(lay.ox, 0.0, lay.oz), screen_axes=np.eye(3), species=self.species,
            cell=lay.cell_physical, mode=mode, xdmf=True,
            engine="liggghts", engine_version=L.version(cfg.liggghts.library))
        if self.rank == 0 and os.path.exists(self.perf_path()):
            os.remove(self.perf_path())
        v = cfg.vibration
        self.log("scene %s on LIGGGHTS: plate %.4g x %.4g m, %d plate + %d wall triangles, feed %.0f /s, "
                 "dt = %.4g s (%.2f x PWave %.4g s; limit %.2f x for e = %g)%s, vibration %s f = %g Hz "
                 "a = %g m (%s)" % (
                     lay.kind, lay.plate_length, lay.plate_width, self.n_plate, self.n_walls, lay.rate,
                     self.dt, self.dt / self.est["pwave_dt"], self.est["pwave_dt"],
                     self.est["limit_factor"], self.est["restitution_min"],
                     " FORCED above the limit" if self.est.get("forced") else "", v.direction,
                     v.frequency_hz, v.amplitude_m, v.method))
        return self

    def _initial_bed(self):
        cfg, lay, fd = self.cfg, self.lay, self.cfg.feed
        vols = [0.0, 0.0]
        want = []
        for _ in range(fd.initial_particles):
            s = geo.next_species(vols, fd.small_volume_fraction)
            vols[s] += self.species[s]["radius"] ** 3
            want.append(s)
        want.sort(key=lambda s: -self.species[s]["radius"])   # large first, as on YADE
        radii = np.array([self.species[s]["radius"] for s in want])
        period = (lay.cell_physical[0], lay.cell_physical[1], 0.0)
        pos, ok = geo.place_spheres(self.rng, radii, lay.bed_lo, lay.bed_hi, period=period)
        placed = [want[k] for k in np.flatnonzero(ok)]
        self.state.placement_failures += int(len(ok) - ok.sum())
        first = 1
        for p in pos:
            self.cmd("create_atoms %d single %r %r %r units box" % (PARTICLE_TYPE, *map(float, p)))
        tags = np.arange(first, first + len(placed))
        rho = cfg.material.particle_density_kg_m3
        for s in (SMALL, LARGE):
            sel = tags[np.array(placed, int) == s] if len(placed) else []
            for lo_, hi_ in _runs(sel):
                self.cmd("set atom %d*%d diameter %r density %r" % (lo_, hi_, 2 * self.species[s]["radius"], rho))
            self.state.fed[s] += len(sel)
            self.state.fed_volume[s] += len(sel) * self.species[s]["radius"] ** 3
        if cfg.vibration.method == "frame" and len(placed):  # at rest in the lab
            vr = -self.screen_motion(0.0)[1]
            self.cmd("velocity all set %r %r %r units box" % tuple(map(float, vr)))

    # ---- gathers
    def gather(self, full=False):
        """(tag, radius, pos, vel[, mass, angvel]) of the particles, sorted by tag."""
        lm = self.lmp
        tag = lm.atom_vector("id", ctypes_int())
        rad = lm.atom_vector("radius")
        x = lm.atom_array("x")
        v = lm.atom_array("v")
        if self.mpi is not None:          # every rank gets every particle (rank order, then sorted)
            cols = [tag[:, None].astype(float), rad[:, None], x, v]
            if full:
                cols += [lm.atom_vector("rmass")[:, None], lm.atom_array("omega")]
            g = self.mpi.allgather_rows(np.hstack(cols) if len(tag) else np.zeros((0, 12 if full else 8)))
            order = np.argsort(g[:, 0], kind="stable")
            g = g[order]
            tag, rad, x, v = g[:, 0].astype(np.int64), g[:, 1], g[:, 2:5], g[:, 5:8]
            order = np.arange(len(tag))
            if self.dead:
                alive = ~np.isin(tag, np.fromiter(self.dead, np.int64))
                self.dead.intersection_update(int(t) for t in tag)
                order = order[alive]
            out = [tag[order], rad[order], x[order], v[order]]
            if full:
                out += [g[order, 8], g[order, 9:12]]
            return out
        order = np.argsort(tag, kind="stable")
        if self.dead:
            alive = ~np.isin(tag[order], np.fromiter(self.dead, np.int64))
            self.dead.intersection_update(int(t) for t in tag)      # forget the dropped ones
            order = order[alive]
        out = [tag[order], rad[order], x[order], v[order]]
        if full:
            out += [lm.atom_vector("rmass")[order], lm.atom_array("omega")[order]]
        return out

    # ---- the segment hooks
    def tick(self):
        t0 = time.perf_counter()
        st, lay, cfg = self.state, self.lay, self.cfg
        tag, rad, pos, vel = self.gather()
        self._lost(tag)
        disp0 = self.screen_motion()[0] if cfg.vibration.method == "frame" else 0.0
        prev = (tag, rad, pos + disp0)
        if len(tag):
            why = guard_reason(cfg.guard, lay, tag, rad, pos, vel)
            if why:
                st.guard_message = guard_message(why, self.time, self.step, self.dt, self.est["pwave_dt"])
                raise GuardStop(st.guard_message)
            gone, through = gone_from_deck(lay, pos)
            if gone.any():
                idx = np.flatnonzero(gone)
                disp = self.screen_motion()[0] if cfg.vibration.method == "frame" else np.zeros(3)
                p = pos[idx] + disp
                p += wrap_shift(p, lay.cell_physical)
                sp = (rad[idx] > self.r_split).astype(np.int64)
                kind = np.where(through[idx], schema.PASSAGE_THROUGH, schema.PASSAGE_DISCHARGE)
                for s in (SMALL, LARGE):
                    st.passed[s] += int(np.sum((kind == schema.PASSAGE_THROUGH) & (sp == s)))
                    st.discharged[s] += int(np.sum((kind == schema.PASSAGE_DISCHARGE) & (sp == s)))
                self.passage_buf.append({"time": np.full(len(idx), self.time), "id": tag[idx],
                                         "species": sp, "radius": rad[idx], "pos": p, "kind": kind})
                self._bury(tag[idx])
                if lay.periodic_x:
                    for s_ in (SMALL, LARGE):
                        st.refeed[s_] += int(np.sum((kind == schema.PASSAGE_THROUGH) & (sp == s_)))
                keep = ~gone
                rad, pos = rad[keep], pos[keep]
        changed = self._feed(rad, pos)
        self._buried_last = set(int(t) for t in self.dead)
        self._prev = prev
        self.tick_time += time.perf_counter() - t0
        return changed

    def _feed(self, rad, pos):
        """The particles due (scene_spec.plan_feed: the YADE feeder's rule, random stream and
        carry-over of unplaced beads) added with create_atoms; True if any was added (LIGGGHTS
        then needs a set-up before the next step).  The small ones are created first, then the
        large: LIGGGHTS numbers new atoms from the largest live tag on, so each species is one
        range of tags for `set`."""
        plan = plan_feed(self.cfg, self.lay, self.state, self.rng, self.species, self.v0, self.time,
                         rad, pos, self.screen_motion)
        if plan is None or not plan[0]:
            return False
        sp, new_pos, v_new = plan
        sp = np.asarray(sp, int)
        rho = self.cfg.material.particle_density_kg_m3
        nxt = self._max_tag() + 1           # LIGGGHTS gives each created atom max tag + 1
        for s_ in (SMALL, LARGE):
            sel = np.flatnonzero(sp == s_)
            if not len(sel):
                continue
            for k in sel:
                self.cmd("create_atoms %d single %r %r %r units box" % (PARTICLE_TYPE, *map(float, new_pos[k])))
            r = self.species[s_]["radius"]
            self.cmd("set atom %d*%d diameter %r density %r vx %r vy %r vz %r" % (
                nxt, nxt + len(sel) - 1, 2 * r, rho, *map(float, v_new)))
            nxt += len(sel)
            self.state.fed[s_] += len(sel)
            self.state.fed_volume[s_] += len(sel) * r ** 3
        return True

    def _lost(self, tag):
        """Beads LIGGGHTS dropped on its own (left its box between two ticks): logged as
        discharged at their last known place, so the mass balance holds and says so."""
        prev = getattr(self, "_prev", None)
        if prev is not None and len(prev[0]):
            gone = ~np.isin(prev[0], tag) & ~np.isin(prev[0], np.fromiter(self._buried_last, np.int64))
            if gone.any():
                st, idx = self.state, np.flatnonzero(gone)
                sp = (prev[1][idx] > self.r_split).astype(np.int64)
                for s_ in (SMALL, LARGE):
                    st.discharged[s_] += int(np.sum(sp == s_))
                self.passage_buf.append({"time": np.full(len(idx), self.time), "id": prev[0][idx],
                                         "species": sp, "radius": prev[1][idx], "pos": prev[2][idx],
                                         "kind": np.full(len(idx), schema.PASSAGE_DISCHARGE)})
                self.log("warning: %d bead(s) left LIGGGHTS's box between two ticks (last seen at x = %s m); "
                         "logged as discharged" % (len(idx), ", ".join("%.4g" % v for v in prev[2][idx, 0][:5])))
        self._prev = None

    def _max_tag(self):
        """The largest atom tag in LIGGGHTS now, over all ranks (moved-out atoms included)."""
        import ctypes
        t = self.lmp.atom_vector("id", ctypes.c_int)
        m = float(t.max()) if len(t) else 0.0
        if self.mpi is not None:
            m = float(self.mpi.allgather_rows(np.array([[m]])).max())
        return int(m)

    def _bury(self, tags):
        """Remove particles without a LIGGGHTS set-up: each is moved 1 m beyond the box along x
        (its own spot; z shrink-wraps, so below would only grow the box), and LIGGGHTS drops it
        as a lost atom at its next neighbour-list build, which the 1 m displacement triggers at
        the next step (thermo_modify lost ignore).  A set-up
        (run ... pre yes, or delete_atoms, which needs one) recomputes the mesh-wall forces
        without the mesh's velocity: measured on a bead resting on a vibrating plate, 0.8 mN
        instead of 2.7 mN for one step."""
        lo, hi = self._box()
        for k, t in enumerate(tags):
            a, b = 0.001 + 0.01 * (k % 40), 0.001 + 0.01 * (k // 40 % 40)
            if self.lay.periodic_x:          # x wraps: below the (fixed) bottom instead
                xyz = (lo[0] + a, lo[1] + b, lo[2] - 1.0 - 0.01 * (k // 1600))
            else:
                xyz = (hi[0] + 1.0 + a, lo[1] + b, lo[2] + 0.001 + 0.01 * (k // 1600))
            self.cmd("set atom %d x %r y %r z %r" % (int(t), *xyz))
            self.dead.add(int(t))

    def progress_line(self, t_wall0, step0):
        st = self.state
        el = max(time.time() - t_wall0, 1e-9)
        n = sum(st.fed) - sum(st.passed) - sum(st.discharged)
        return ("t = %.4f / %.4g s  particles %d  fed %d  passed %d (small %d, large %d)  "
                "discharged %d  %.0f steps/s  frames %d" % (
                    self.time, self.cfg.time.duration_s, n, sum(st.fed), sum(st.passed), st.passed[0],
                    st.passed[1], sum(st.discharged), (self.step - step0) / el, st.frames))

    # ---- export
    def _flush_passage(self):
        if not self.passage_buf:
            return
        rows = {k: np.concatenate([r[k] for r in self.passage_buf]) for k in schema.PASSAGE_FIELDS}
        self.writer.append_passage(rows)
        self.passage_buf = []

    def frame_arrays(self):
        cfg, lay = self.cfg, self.lay
        tag, rad, x, v, mass, w = self.gather(full=True)
        disp, svel = self.screen_motion()
        lab = cfg.vibration.method == "frame"
        pos = x + (disp if lab else 0.0)
        vel = v + (svel if lab else 0.0)
        shift = wrap_shift(pos, lay.cell_physical)
        pos = pos + shift
        particles = {"id": tag.astype(np.int64), "species": (rad > self.r_split).astype(np.int64),
                     "radius": rad, "mass": mass, "pos": pos, "vel": vel, "angvel": w}
        contacts = schema.empty_contacts(0)
        if cfg.export.contacts and len(tag):
            contacts = self._contacts(tag, rad, x, shift, disp if lab else np.zeros(3))
        return particles, contacts, {"displacement": disp, "velocity": svel}

    def _rows(self, s, a):
        lm = self.lmp
        tot, ave = lm.compute_scalar(s), lm.compute_scalar(a)
        return int(round(tot / ave)) if ave > 0 else 0

    def _contact_rows(self):
        """The rows of compute pair/gran/local and wall/gran/local (PAIR_COLS, WALL_COLS), of
        every rank.  One rank: `compute reduce` gives the row count.  Several: each rank reads
        its own rows (Liggghts.compute_local_own) and every rank gets all of them (allgather,
        so that every rank makes the same decisions), checked against the reduce's count over
        all ranks; a pair is listed once in all (compute pair/gran/local keeps a pair with a
        ghost atom on the rank whose own atom has the larger tag), and a pair seen twice would
        be kept once (unique_pair_rows)."""
        lm = self.lmp
        n_pair = self._rows("pgs", "pga")          # collective under MPI: every rank calls it
        n_wall = self._rows("wgs", "wga")
        if self.mpi is None:
            return lm.compute_local("pg", n_pair, PAIR_COLS), lm.compute_local("wg", n_wall, WALL_COLS)
        P = self.mpi.allgather_rows(lm.compute_local_own("pg", PAIR_COLS))
        Wl = self.mpi.allgather_rows(lm.compute_local_own("wg", WALL_COLS))
        if len(P) != n_pair or len(Wl) != n_wall:
            raise L.LiggghtsError("contact rows of the ranks: %d pair and %d wall rows, the computes "
                                  "count %d and %d" % (len(P), len(Wl), n_pair, n_wall))
        return unique_pair_rows(P), Wl

    def _contacts(self, tag, rad, x, shift, disp):
        lay = self.lay
        P, Wl = self._contact_rows()
        P = P[np.any(P[:, 3:6] != 0, axis=1)]
        Wl = Wl[np.any(Wl[:, 9:12] != 0, axis=1)]
        i1 = np.searchsorted(tag, P[:, 0].astype(np.int64))
        i2 = np.searchsorted(tag, P[:, 1].astype(np.int64))
        ok = (i1 < len(tag)) & (i2 < len(tag))
        ok &= (tag[np.minimum(i1, len(tag) - 1)] == P[:, 0]) & (tag[np.minimum(i2, len(tag) - 1)] == P[:, 1])
        P, i1, i2 = P[ok], i1[ok], i2[ok]
        period = (lay.plate_length if lay.periodic_x else 0.0, lay.plate_width if lay.periodic_y else 0.0, 0.0)
        d = geo.min_image(x[i2] - x[i1], period)                 # centre 1 -> centre 2 (image)
        dist = np.linalg.norm(d, axis=1)
        nrm = d / np.maximum(dist, 1e-300)[:, None]
        pen = rad[i1] + rad[i2] - dist
        b1 = nrm * (rad[i1] - 0.5 * pen)[:, None]                 # ScGeom's contact point
        b2 = b1 - d
        m = len(P)
        j = np.searchsorted(tag, Wl[:, 8].astype(np.int64))
        okw = (j < len(tag)) & (tag[np.minimum(j, len(tag) - 1)] == Wl[:, 8])
        Wl, j = Wl[okw], j[okw]
        k = len(Wl)
        out = schema.empty_contacts(m + k)
        out["id1"][:m] = P[:, 0].astype(np.int64)
        out["id2"][:m] = P[:, 1].astype(np.int64)
        out["force"][:m] = P[:, 3:6]                              # on i from j (tests/test_liggghts.py)
        out["branch1"][:m] = b1
        out["branch2"][:m] = b2
        out["point"][:m] = x[i1] + b1 + shift[i1] + disp
        out["id1"][m:] = Wl[:, 8].astype(np.int64)
        out["id2"][m:] = schema.WALL_ID
        out["force"][m:] = Wl[:, 9:12]                            # on the particle from the wall
        out["branch1"][m:] = Wl[:, 0:3] - x[j]
        out["point"][m:] = Wl[:, 0:3] + shift[j] + disp
        return out

    def export(self, final=False):
        t0 = time.perf_counter()
        st = self.state
        if st.frames > 0 and self.time <= st.last_frame_time + 0.5 * self.dt:
            return
        particles, contacts, screen = self.frame_arrays()
        if not (np.all(np.isfinite(particles["pos"])) and np.all(np.isfinite(particles["vel"]))
                and np.all(np.isfinite(contacts["force"]))):
            if not final:
                raise GuardStop("non-finite particle state at t = %g s" % self.time)
            return
        self._flush_passage()
        self.writer.write_frame(self.time, self.step, particles, contacts, screen=screen, fed=st.fed)
        st.frames += 1
        st.last_frame_time = self.time
        self.hook_time += time.perf_counter() - t0
        self._perf_row(len(particles["id"]), len(contacts["id1"]))
        k = self.cfg.export.checkpoint_every_frames
        if k > 0 and st.frames % k == 0 and not final and self.step > 0:
            self.checkpoint()

    # ---- performance log (the same rows as YADE's; engines_s = LIGGGHTS's own breakdown)
    def perf_path(self):
        return self.stem + ".perf.jsonl"

    _TIMING = re.compile(r"^(Pair|Neigh|Comm|Outpt|Output|Modify|Other)\s+time \(%\) = ([0-9.eE+-]+)")

    def _read_timing(self):
        """Add the timing breakdowns LIGGGHTS printed since the last look (one per segment)."""
        try:
            with open(self.screen_file, "rb") as fh:
                fh.seek(self._screen_pos)
                data = fh.read()
        except OSError:
            return
        end = data.rfind(b"\n") + 1           # whole lines only: LIGGGHTS may be mid-line
        self._screen_pos += end
        for ln in data[:end].decode(errors="replace").splitlines():
            mt = self._TIMING.match(ln.strip())
            if mt:
                key = mt.group(1).lower()
                try:
                    self.timing[key] = self.timing.get(key, 0.0) + float(mt.group(2))
                except ValueError:
                    pass

    def _perf_row(self, beads, contacts):
        if not self.cfg.export.perf_log or self.rank:
            return
        now = time.time()
        self.state.wall_s += now - self.wall_mark
        self.wall_mark = now
        self._read_timing()
        row = {"t": self.time, "iter": self.step, "wall_s": round(self.state.wall_s, 4), "beads": beads,
               "contacts": contacts, "ranks": self.cfg.time.ranks, "hook_s": round(self.hook_time, 4),
               "tick_s": round(self.tick_time, 4), "engine": "liggghts",
               "engines_s": {k: round(v, 5) for k, v in self.timing.items()}}
        self.timing = {}
        with open(self.perf_path(), "a") as fh:
            fh.write(json.dumps(row) + "\n")

    # ---- checkpoints
    def checkpoint(self):
        """write_restart (new name each time), then atomically point the JSON at it."""
        jpath = checkpoint_json(self.out_path)
        rname = os.path.basename(self.stem) + ".ckpt.%d.restart" % self.step
        rpath = os.path.join(os.path.dirname(jpath), rname)
        self.cmd("write_restart %s" % (rpath + ".tmp"))     # collective; rank 0 writes the file
        if self.mpi is not None:
            self.mpi.barrier()
        if self.rank:
            return
        os.replace(rpath + ".tmp", rpath)
        old = None
        if os.path.exists(jpath):
            try:
                with open(jpath) as fh:
                    old = json.load(fh).get("scene")
            except (OSError, ValueError):
                old = None
        ck = {"scene": rname, "time": self.time, "iteration": self.step, "engine": "liggghts",
              "dead": sorted(self.dead),
              "state": json.loads(self.state.to_json()), "config": json.loads(self.cfg.to_json())}
        with open(jpath + ".tmp", "w") as fh:
            json.dump(ck, fh)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(jpath + ".tmp", jpath)
        if old and old != rname:
            try:
                os.remove(os.path.join(os.path.dirname(jpath), old))
            except OSError:
                pass

    def resume(self):
        from ..config import ConfigError
        jpath = checkpoint_json(self.out_path)
        if not os.path.exists(jpath):
            raise ConfigError("--resume: no checkpoint %s (export.checkpoint_every_frames = %d); "
                              "the run cannot be continued" % (jpath, self.cfg.export.checkpoint_every_frames))
        try:
            with open(jpath) as fh:
                ck = json.load(fh)
            rpath = os.path.join(os.path.dirname(jpath), ck["scene"])
        except (OSError, ValueError, KeyError, TypeError) as e:
            raise ConfigError("--resume: the checkpoint %s is unreadable (%s)" % (jpath, e)) from None
        if ck.get("engine") != "liggghts":
            raise ConfigError("--resume: the checkpoint %s was written by another engine (%s); "
                              "resume it with engine = %s" % (jpath, ck.get("engine", "yade"),
                                                              ck.get("engine", "yade")))
        if not os.path.exists(rpath):
            raise ConfigError("--resume: the checkpoint %s names the restart file %s, which is missing"
                              % (jpath, rpath))
        diff = config_difference(ck["config"], json.loads(self.cfg.to_json()))
        if diff is not None:
            raise ConfigError("--resume: the configuration differs from the run's in %s; only "
                              "time.duration_s, time.threads and time.ranks may change" % diff)
        if self.rank == 0:
            w = reopen_for_resume(self.out_path, self.perf_path(), ck["time"])
        else:
            w = _NullWriter()
        if self.mpi is not None:        # rank 0's frame count, on every rank
            w.next_index = int(self.mpi.allgather_rows(np.array([[w.next_index]], float) if self.rank == 0
                                                       else np.zeros((0, 1)))[0, 0])
        self.state = RunState(**ck["state"])
        self.dead = set(int(t) for t in ck.get("dead", []))
        self.step = int(ck["iteration"])
        self.open_engine()
        self._mesh_files()
        self.lmp.commands(self.input_lines(restart=rpath))
        got = self.lmp.ntimestep()
        if got != self.step:
            raise ConfigError("--resume: the restart file %s is at step %d, the checkpoint says %d"
                              % (rpath, got, self.step))
        self.writer = w
        self.state.frames = w.next_index
        self.log("resumed %s at t = %.6g s (step %d) from %s" % (self.out_path, ck["time"], self.step, ck["scene"]))
        return self

    # ---- run
    def _segment(self, n, setup):
        """Advance n steps; setup: LIGGGHTS's set-up first (after atoms were deleted or added)."""
        self.cmd("run %d pre %s post yes" % (n, "yes" if setup else "no"))
        self.step += n

    def run(self, duration=None):
        cfg = self.cfg
        T = cfg.time.duration_s if duration is None else duration
        t_wall0 = time.time()
        self.wall_mark = t_wall0
        step0 = self.step
        last_progress = time.time()
        n_end = int(math.ceil(T / self.dt - 1e-9))
        e = cfg.export
        every = e.every_steps if e.every_steps > 0 else max(1, int(round(e.every_s / self.dt)))
        tick = max(1, int(cfg.guard.check_every_steps))
        setup = True
        if self.step == 0 and self.state.frames == 0:
            self.cmd("run 0 post no")       # neighbour lists and computes of the initial state
            self.export()
            setup = False
        while self.step < n_end:
            nxt_tick = (self.step // tick + 1) * tick
            nxt_frame = (self.step // every + 1) * every
            target = min(nxt_tick, nxt_frame, n_end)
            self._segment(target - self.step, setup)
            setup = False
            if self.step % tick == 0 or self.step == n_end:
                setup = self.tick()
            if self.step % every == 0 and self.step < n_end:
                self.export()
            now = time.time()
            if now - last_progress >= e.progress_every_s:
                last_progress = now
                self.log(self.progress_line(t_wall0, step0))
        self._flush_passage()
        self.export(final=True)
        self.log(self.progress_line(t_wall0, step0))
        return 0


    def mass_balance(self):
        st = self.state
        tag, rad, _, _ = self.gather()
        present = len(tag)
        return {"fed": list(st.fed), "passed": list(st.passed), "discharged": list(st.discharged),
                "present": present,
                "ok": sum(st.fed) == present + sum(st.passed) + sum(st.discharged)}

    def close(self):
        if self.writer is not None:
            self.writer.close()
        if self.lmp is not None:
            self.lmp.close()
            self.lmp = None
        if self.mpi is not None:
            self.mpi.finalize()


class _NullWriter:
    """The run file's stand-in on ranks > 0 (rank 0 writes the file)."""
    next_index = 0

    def write_frame(self, *a, **k):
        return None

    def append_passage(self, *a, **k):
        return None

    def set_status(self, *a, **k):
        return None

    def close(self):
        return None


def unique_pair_rows(P):
    """Each sphere-sphere pair once (whichever of (i, j) / (j, i) comes first), from rows of
    compute pair/gran/local (tag i, tag j, ...) gathered from the ranks; the order of the first
    occurrences is kept.  (Wall rows need no such step: fix wall/gran handles a bead on its own
    rank only, and one bead may have two rows on one triangle: an edge contact, seen on a bed
    at rest, that carries its share of the weight.)"""
    a, b = P[:, 0].astype(np.int64), P[:, 1].astype(np.int64)
    key = np.minimum(a, b) * (1 << 31) + np.maximum(a, b)
    _, first = np.unique(key, return_index=True)
    return P[np.sort(first)]


def ctypes_int():
    import ctypes
    return ctypes.c_int


def _runs(tags):
    """Consecutive runs (lo, hi) of a sorted integer array."""
    tags = [int(t) for t in tags]
    out = []
    for t in tags:
        if out and t == out[-1][1] + 1:
            out[-1][1] = t
        else:
            out.append([t, t])
    return [tuple(r) for r in out]
