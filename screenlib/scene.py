"""The YADE engine: the scene of screenlib.scene_spec (layout, species, run state, the removal
and guard rules) built in YADE from a RunConfig; the LIGGGHTS engine is screenlib.liggghts.

Screen surface (screen.surface): "facets" (triangles, two per rectangle of the plate),
"boxes" (Box bodies: full-length bar rows plus the pieces between holes, walls as slabs),
"woven" (a plain-weave wire mesh as facets, or with screen.weave_wires = "cylinders" as round
wires: chains of GridConnection cylinders; walls as facets) or "flat" (a deck of Box bodies
without holes, cut only where the periodic cell demands), see docs/scene.md and
docs/facet-artefact.md.

Engines: collider (masks: screen 6, spheres 3, avoidSelfInteractionMask 4; explicit
verletDist), Hertz-Mindlin with per-pair MatchMakers for restitution and friction, the screen
motion (HarmonicMotionEngine on the screen bodies, or a static screen with g(t) in the plate frame),
NewtonIntegrator, and two PyRunners: `tick` (feed, removal + passage log, run guard, progress)
every guard.check_every_steps, and `export` (one frame through schema.RunWriter).

YADE is imported inside functions only: this module imports in the venv too.  All run state
lives in one JSON-serialisable RunState; PyRunner commands resolve the hooks through the
module attribute HOOKS (`import screenlib.scene as _s; _s.HOOKS.tick()`), so they keep
working after O.load() once a Session is re-attached.
"""
from __future__ import annotations

import dataclasses
import json
import math
import time
import traceback
from dataclasses import dataclass, field

import numpy as np

from . import geometry as geo
from . import schema
from . import timestep as ts
from .scene_spec import (LARGE, SMALL, GuardStop, Layout, RunState, checkpoint_json,  # noqa: F401
                         config_difference, frame_gravity, gone_from_deck, gravity_period, plan_feed,
                         reopen_for_resume, round_wires,
                         guard_message, guard_reason, layout, remove_checkpoints, screen_boxes,
                         screen_triangles, species_table, wrap_shift)

HOOKS = None           # the active Session (PyRunner commands call through it)
SCREEN_MASK, SPHERE_MASK, AVOID_SELF_MASK = 6, 3, 4
FACET_MASK = SCREEN_MASK   # the old name (the screen was facets only); drivers and benchmarks use it
TICK_CMD = "import screenlib.scene as _s; _s.HOOKS.tick()"
EXPORT_CMD = "import screenlib.scene as _s; _s.HOOKS.export()"
GRAVITY_CMD = "import screenlib.scene as _s; _s.HOOKS.gravity()"
SPEED_CMD = "import screenlib.scene as _s; _s.HOOKS.speed_check()"
SPECIES_COLORS = ((0.20, 0.45, 0.80), (0.85, 0.45, 0.15))   # small, large: YADE's viewer only
ROLLING_CMD = "import screenlib.scene as _s; _s.HOOKS.rolling()"
WIRES_CMD = "import screenlib.scene as _s; _s.HOOKS.wire_duplicates()"


def cdt_torques(mu_r, radius, fn_sum, angvel, inertia, t_update):
    """EDEM's constant directional torque (Ai et al. 2011, Powder Technol. 206, model A), summed
    over a particle's contacts: T = -mu_r R sum|F_n| w/|w|, capped at I |w| / t_update so that a
    torque held for t_update stops a spin but never reverses it (the static limit).  Arrays:
    radius, fn_sum, inertia (N,), angvel (N, 3); returns (N, 3) torques [N m]."""
    w = np.asarray(angvel, float).reshape(-1, 3)
    wn = np.linalg.norm(w, axis=1)
    mag = np.minimum(mu_r * np.asarray(radius, float) * np.asarray(fn_sum, float),
                     np.asarray(inertia, float) * wn / t_update)
    with np.errstate(invalid="ignore", divide="ignore"):
        unit = np.where(wn[:, None] > 0, w / np.where(wn > 0, wn, 1.0)[:, None], 0.0)
    return -mag[:, None] * unit


# ---------------------------------------------------------------- the session
class Session:
    """Holds config, layout, state, writer and the hook functions of one run."""

    def __init__(self, cfg, out_path, yade, dt, est, writer=None, quiet=False):
        self.cfg, self.out_path, self.yade, self.dt, self.est = cfg, out_path, yade, dt, est
        self.lay = layout(cfg)
        self.state = RunState()
        self.rng = np.random.default_rng(cfg.feed.seed)
        self.writer = writer
        self.quiet = quiet
        self.species = species_table(cfg)
        self.r_split = 0.5 * (self.species[0]["radius"] + self.species[1]["radius"])
        self.passage_buf = []
        self.error = None
        self.t_wall0 = time.time()
        self.iter0 = 0
        self.last_progress = time.time()
        self.hook_time = 0.0             # wall time spent in export()
        self.tick_time = 0.0
        g0 = geo.gravity_vector(cfg.screen.inclination_deg)
        self.g0 = g0
        v = cfg.vibration
        self.vib_dir = geo.vibration_direction(v.direction, cfg.screen.inclination_deg, v.throw_angle_deg)
        self.omega = 2 * math.pi * v.frequency_hz
        self.v0 = cfg.feed.feed_velocity_m_s * g0 / np.linalg.norm(g0)
        self.gravity_period = gravity_period(self.omega, dt, v.frame_phase_step_rad)
        self.perf_last = {}
        self.wall_mark = time.time()
        self.sphere_ids = None        # {id: (radius, State)} of the live spheres (see _live)
        self.wire_node1 = None        # round wires: {GridConnection id: its first node's id}

    # ---- helpers
    def log(self, msg):
        if not self.quiet:
            print(msg, flush=True)

    @property
    def O(self):
        return self.yade.wrapper.Omega()

    def screen_motion(self):
        """(displacement, velocity) of the rigid screen now."""
        O = self.O
        v = self.cfg.vibration
        if v.method == "frame":
            return geo.screen_motion(O.time, v.amplitude_m, v.frequency_hz, self.vib_dir)
        b = O.bodies[self.state.screen_ref_id]
        p, vel = b.state.pos, b.state.vel
        d = np.array([p[0], p[1], p[2]]) - np.array(self.state.screen_ref_pos0)
        return d, np.array([vel[0], vel[1], vel[2]])

    def _live(self):
        """{id: (radius, State)} of the spheres in the scene, in id order, tracked as they are
        added and erased (one scan of O.bodies after a build or resume): the gathers below
        then skip the thousands of screen bodies (measured on the full screen: 40 % of a
        gather's time) and read each sphere's State directly (YADE integrates a body's State
        in place), without a container, Body or Shape lookup per sphere and tick."""
        if self.sphere_ids is None:
            Sphere = self.yade.wrapper.Sphere
            self.sphere_ids = {b.id: (b.shape.radius, b.state) for b in self.O.bodies
                               if b.shape.__class__ is Sphere}
        return self.sphere_ids

    def _live_spheres(self):
        """Ids of the spheres in the scene, ascending."""
        return list(self._live())

    def _spheres(self, full=False):
        """Gather the spheres' data into numpy arrays, rows in id order (one Python loop over
        the live spheres into one flat list: numpy converts a flat list of floats several
        times faster than a list of row tuples)."""
        vals = []
        ex = vals.extend
        live = self._live().items()
        if full:
            for i, (r, st) in live:
                p, v, w = st.pos, st.vel, st.angVel
                ex((i, r, st.mass, p[0], p[1], p[2], v[0], v[1], v[2], w[0], w[1], w[2]))
            return np.array(vals, float).reshape(-1, 12)
        for i, (r, st) in live:
            p, v = st.pos, st.vel
            ex((i, r, p[0], p[1], p[2], v[0], v[1], v[2]))
        return np.array(vals, float).reshape(-1, 8)

    def _wrap(self, pos):
        """Positions wrapped into the cell along the physically periodic axes; returns the shift."""
        return wrap_shift(pos, self.lay.cell_physical)

    # ---- hooks (called from PyRunners; exceptions are kept and stop the run)
    def _guarded(self, fn):
        try:
            fn()
        except GuardStop as e:
            O = self.O
            self.state.guard_message = "run guard: %s at t = %.6g s (iteration %d) with dt = %.4g s" % (
                e, O.time, O.iter, self.dt)
            O.stopAtIter = O.iter + 1
        except Exception:          # noqa: BLE001 - re-raised by run()
            self.error = traceback.format_exc()
            self.O.stopAtIter = self.O.iter + 1

    def tick(self):
        t0 = time.perf_counter()
        self._guarded(self._tick)
        self.tick_time += time.perf_counter() - t0

    def export(self):
        t0 = time.perf_counter()
        self._guarded(self._export)
        self.hook_time += time.perf_counter() - t0

    def rolling(self):
        """cdt rolling resistance: permanent torques from this step's contacts and spins,
        held for material.rolling_every_steps steps (cdt_torques)."""
        self._guarded(self._rolling)

    def _rolling(self):
        O = self.O
        m = self.cfg.material
        fn = {}
        for i in O.interactions:
            if not i.isReal:
                continue
            f = i.phys.normalForce.norm()
            if f > 0:
                fn[i.id1] = fn.get(i.id1, 0.0) + f
                fn[i.id2] = fn.get(i.id2, 0.0) + f
        Sphere = self.yade.wrapper.Sphere
        ids, rad, fs, ws, ins = [], [], [], [], []
        for bid, f in fn.items():
            b = O.bodies[bid]
            if b is None or b.shape.__class__ is not Sphere:
                continue
            w = b.state.angVel
            ids.append(bid); rad.append(b.shape.radius); fs.append(f)
            ws.append((w[0], w[1], w[2])); ins.append(b.state.inertia[0])
        T = cdt_torques(m.rolling_friction, rad, fs, np.array(ws, float).reshape(-1, 3), ins,
                        m.rolling_every_steps * O.dt) if ids else np.zeros((0, 3))
        prev = getattr(self, "_cdt_ids", None)
        if prev is None:       # first call (also after a resume): clear every sphere's torque
            prev = {b.id for b in O.bodies if b is not None and b.shape.__class__ is Sphere}
        for bid in prev.difference(ids):            # no contact any more: no torque
            if bid < len(O.bodies) and O.bodies[bid] is not None:
                O.forces.setPermT(bid, (0.0, 0.0, 0.0))
        for bid, t in zip(ids, T):
            O.forces.setPermT(bid, (float(t[0]), float(t[1]), float(t[2])))
        self._cdt_ids = set(ids)

    def wire_duplicates(self):
        """Round wires (screen.weave_wires = "cylinders"): erase the stale sphere-cylinder
        interactions a contact leaves behind when it slides from one cylinder of a wire onto the
        next.  YADE's Ig2_Sphere_GridConnection_ScGridCoGeom (pkg/common/Grid.cpp) hands the
        contact over by sharing its geometry and physics with the new interaction and flags the
        old one a duplicate; only the Law2_ScGridCoGeom_* laws (linear) skip and erase it,
        Law2_ScGeom_MindlinPhys_Mindlin applies the shared force once per interaction (measured:
        a bead sliding along two wires gained one extra contact per node it passed).  The stale
        one is recognised by its geometry: last computed by the new cylinder, so its first node
        (ScGridCoGeom.id3) is not the old cylinder's; or by its duplicate flag: a contact whose
        sphere has moved past the cylinder's end into the next one's range keeps its last
        geometry, un-updated (isDuplicate = 1, trueInt = -1), and would keep its force for
        ever if the next cylinder does not take it over.  Run every
        guard.speed_check_steps steps and before a frame is written."""
        t0 = time.perf_counter()
        if self.wire_node1 is None:
            self.wire_node1 = wire_first_nodes(self.yade)
        self.state.wire_duplicates_erased += erase_wire_duplicates(self.yade, self.wire_node1)
        self.hook_time += time.perf_counter() - t0

    def gravity(self):
        """method = "frame": g(t) = g0 + a w^2 sin(w t) d (the inertial force of the screen's
        translation, eq. 5.3 differentiated twice), held for the next `gravity_period` steps
        at its exact mean over the times those steps sample (t_i + dt/2 .. t_i + (k + 1/2) dt:
        this runner follows NewtonIntegrator, so steps i+1 .. i+k use it).  With the mean, a
        free particle's velocity is exact at every update; within a block the error is
        O((k w dt)^2) of a w^2 (k w dt <= vibration.frame_phase_step_rad = 0.01)."""
        O = self.O
        g = frame_gravity(self.g0, self.cfg.vibration.amplitude_m, self.omega, self.vib_dir,
                          O.time + 0.5 * self.dt, self.gravity_period * self.dt)
        self.newton.gravity = (float(g[0]), float(g[1]), float(g[2]))

    def speed_check(self):
        """Cheap guard between ticks (every guard.speed_check_steps steps): the kinetic energy per
        mass from YADE's C++ utils.kineticEnergy().  An explosion grows by orders of magnitude
        within a few tens of steps and then slows every step down (measured: with the full
        tick every 200 steps a forced 4x PWave run crawled for minutes; checking every 10
        steps stopped it at iteration 640).  NewtonIntegrator.maxVelocitySq is not a
        measurement in this YADE (it stayed 2.0), hence the energy."""
        if self.state.guard_message:
            return
        mass = getattr(self, "_guard_mass", 0.0)
        if mass <= 0.0:
            return
        from yade import utils
        ek = float(utils.kineticEnergy()) / mass
        lim = self.cfg.guard.max_kinetic_energy_per_mass_j_kg
        if not ek <= lim:
            O = self.O
            self.state.guard_message = (
                "run guard: kinetic energy per mass %.3g J/kg exceeds "
                "guard.max_kinetic_energy_per_mass_j_kg = %g at t = %.6g s (iteration %d) with "
                "dt = %.4g s (%.2f x the P-wave step): the integration is unstable; reduce "
                "time.dt_s or time.dt_safety" % (ek, lim, O.time, O.iter, self.dt,
                                                 self.dt / self.est["pwave_dt"]))
            O.stopAtIter = O.iter + 1

    # ---- tick: removal, guard, feed, progress
    def _tick(self):
        O = self.O
        lay, cfg, st = self.lay, self.cfg, self.state
        a = self._spheres()
        ids, rad, pos, vel = a[:, 0].astype(np.int64), a[:, 1], a[:, 2:5], a[:, 5:8]
        if len(ids):
            self._guard(ids, rad, pos, vel)
            if st.guard_message:
                return
            gone, through = gone_from_deck(lay, pos)
            if gone.any():
                idx = np.flatnonzero(gone)
                disp = self.screen_motion()[0] if cfg.vibration.method == "frame" else np.zeros(3)
                p = pos[idx] + disp
                p += self._wrap(p)
                sp = (rad[idx] > self.r_split).astype(np.int64)
                kind = np.where(through[idx], schema.PASSAGE_THROUGH, schema.PASSAGE_DISCHARGE)
                for k, i in enumerate(idx):
                    O.bodies.erase(int(ids[i]))
                    self.sphere_ids.pop(int(ids[i]), None)
                    if kind[k] == schema.PASSAGE_THROUGH:
                        st.passed[sp[k]] += 1
                        if lay.periodic_x:
                            st.refeed[sp[k]] += 1
                    else:
                        st.discharged[sp[k]] += 1
                self.passage_buf.append({"time": np.full(len(idx), O.time), "id": ids[idx],
                                         "species": sp, "radius": rad[idx], "pos": p, "kind": kind})
                keep = ~gone
                rad, pos = rad[keep], pos[keep]
        self._feed(rad, pos)
        now = time.time()
        if now - self.last_progress >= cfg.export.progress_every_s:
            self.last_progress = now
            self.log(self.progress_line())

    def progress_line(self):
        O = self.O
        st = self.state
        el = max(time.time() - self.t_wall0, 1e-9)
        n = sum(st.fed) - sum(st.passed) - sum(st.discharged)
        return ("t = %.4f / %.4g s  particles %d  fed %d  passed %d (small %d, large %d)  "
                "discharged %d  %.0f steps/s  frames %d" % (
                    O.time, self.cfg.time.duration_s, n, sum(st.fed), sum(st.passed), st.passed[0],
                    st.passed[1], sum(st.discharged), (O.iter - self.iter0) / el, st.frames))

    def _guard(self, ids, rad, pos, vel):
        st, lay = self.state, self.lay
        O = self.O
        # total particle mass, cached for speed_check between ticks
        self._guard_mass = float(self.cfg.material.particle_density_kg_m3 * 4.0 / 3.0 * math.pi
                                 * np.sum(rad ** 3))
        why = guard_reason(self.cfg.guard, lay, ids, rad, pos, vel)
        if why:
            st.guard_message = guard_message(why, O.time, O.iter, self.dt, self.est["pwave_dt"])
            O.stopAtIter = O.iter + 1

    def _feed(self, rad, pos):
        """Insert the particles due since the last call (rate, plus queued re-feeds): the plan
        of scene_spec.plan_feed, added as YADE spheres."""
        plan = plan_feed(self.cfg, self.lay, self.state, self.rng, self.species, self.v0, self.O.time,
                         rad, pos, self.screen_motion)
        if plan is None:
            return None
        return self._add_spheres(*plan)

    def _add_spheres(self, species, positions, v0):
        """Add spheres of the given species at positions (k, 3) moving at v0; their ids.  Each
        species has one display colour (SPECIES_COLORS): without one, yade.utils.sphere draws a
        random colour and reseeds Python's random module from the OS for it, half the cost of
        creating a sphere (measured 70 -> 32 us a sphere); the colour is not physics and no
        output stores it."""
        O = self.O
        utils = self.yade.utils
        bodies = []
        vel = tuple(map(float, v0))
        for s, p in zip(species, positions):
            r = self.species[s]["radius"]
            b = utils.sphere(tuple(float(c) for c in p), r, material=self.mat_p, mask=SPHERE_MASK,
                             color=SPECIES_COLORS[s % len(SPECIES_COLORS)])
            b.state.vel = vel
            bodies.append(b)
            self.state.fed[s] += 1
            self.state.fed_volume[s] += r ** 3
        if not bodies:
            return []
        ids = O.bodies.append(bodies)
        live = self.sphere_ids
        if live is not None:
            last = next(reversed(live), -1) if live else -1
            for b, i in zip(bodies, ids):
                live[int(i)] = (b.shape.radius, b.state)
            if ids and int(min(ids)) <= last:       # kept in id order (YADE appends at the end)
                self.sphere_ids = dict(sorted(live.items()))
        return ids

    # ---- export
    def _flush_passage(self):
        if not self.passage_buf:
            return
        rows = {k: np.concatenate([r[k] for r in self.passage_buf]) for k in schema.PASSAGE_FIELDS}
        self.writer.append_passage(rows)
        self.passage_buf = []

    def frame_arrays(self):
        """(particles, contacts, screen) of the current state, as the contract's dicts."""
        cfg = self.cfg
        a = self._spheres(full=True)
        n = len(a)
        disp, svel = self.screen_motion()
        lab = cfg.vibration.method == "frame"
        pos = a[:, 3:6] + (disp if lab else 0.0)
        vel = a[:, 6:9] + (svel if lab else 0.0)
        shift = self._wrap(pos)
        pos = pos + shift
        ids = a[:, 0].astype(np.int64)
        particles = {"id": ids, "species": (a[:, 1] > self.r_split).astype(np.int64), "radius": a[:, 1],
                     "mass": a[:, 2], "pos": pos, "vel": vel, "angvel": a[:, 9:12]}
        contacts = schema.empty_contacts(0)
        if cfg.export.contacts and n:
            contacts = self._contacts(ids, a[:, 3:6], shift, disp if lab else np.zeros(3))
        return particles, contacts, {"displacement": disp, "velocity": svel}

    def _contacts(self, ids, raw_pos, shift, disp):
        O = self.O
        h = O.cell.hSize if O.periodic else None
        H = np.array([[h[i, j] for j in range(3)] for i in range(3)]) if h is not None else np.zeros((3, 3))
        rows = []
        ap = rows.append
        for i in O.interactions.all(True):
            cp = i.geom.contactPoint
            f = i.phys.normalForce + i.phys.shearForce
            cd = i.cellDist
            ap((i.id1, i.id2, cp[0], cp[1], cp[2], f[0], f[1], f[2], cd[0], cd[1], cd[2]))
        c = np.array(rows, float).reshape(-1, 11)
        c = c[np.any(c[:, 5:8] != 0, axis=1)]   # real interactions without overlap carry no force
        m = len(c)
        if m == 0:
            return schema.empty_contacts(0)
        i1, i2 = _lookup(ids, c[:, 0]), _lookup(ids, c[:, 1])
        cp, fvec = c[:, 2:5], c[:, 5:8]
        shift2 = c[:, 8:11] @ H.T                 # image of id2: pos2 + hSize * cellDist
        wall = (i1 < 0) | (i2 < 0)                # a screen body (facet or box: id1; round wire: id2) on one side
        both = ~wall
        out = schema.empty_contacts(m)
        # sphere-sphere: force on id1 is -(Fn + Fs); the point lies at id1's (unwrapped) image
        p1 = np.where(i1[:, None] >= 0, raw_pos[np.maximum(i1, 0)], 0.0)
        p2 = np.where(i2[:, None] >= 0, raw_pos[np.maximum(i2, 0)], 0.0)
        out["id1"] = np.where(both, c[:, 0], 0).astype(np.int64)
        out["id2"] = np.where(both, c[:, 1], schema.WALL_ID).astype(np.int64)
        out["force"] = np.where(both[:, None], -fvec, fvec)
        b1 = cp - p1
        b2 = cp - (p2 + shift2)
        out["branch1"] = np.where(both[:, None], b1, 0.0)
        out["branch2"] = np.where(both[:, None], b2, 0.0)
        s1 = shift[np.maximum(i1, 0)]
        out["point"] = np.where(both[:, None], cp + s1 + disp, 0.0)
        # screen-sphere: the particle is id2 in YADE (Ig2_Facet_Sphere / Ig2_Box_Sphere swap the
        # order, normal from the screen body to the sphere); report it as id1, force on it = +(Fn + Fs)
        fw = wall & (i2 >= 0)
        out["id1"][fw] = c[fw, 1].astype(np.int64)
        out["branch1"][fw] = b2[fw]
        out["point"][fw] = (cp - shift2)[fw] + shift[i2[fw]] + disp
        # a round wire (GridConnection) is id2 (Ig2_Sphere_GridConnection_ScGridCoGeom: the sphere
        # first, normal from it to the wire): force on the sphere = -(Fn + Fs)
        fw1 = wall & (i1 >= 0) & (i2 < 0)
        out["id1"][fw1] = c[fw1, 0].astype(np.int64)
        out["force"][fw1] = -fvec[fw1]
        out["branch1"][fw1] = b1[fw1]
        out["point"][fw1] = cp[fw1] + shift[i1[fw1]] + disp
        return out

    def _export(self, final=False):
        O = self.O
        st = self.state
        if O.time <= st.last_frame_time + 0.5 * self.dt and st.frames > 0:
            return
        if self.cfg.screen.weave_wires == "cylinders":
            self.wire_duplicates()        # no doubled wire contact in the frame
        particles, contacts, screen = self.frame_arrays()
        if not (np.all(np.isfinite(particles["pos"])) and np.all(np.isfinite(particles["vel"]))
                and np.all(np.isfinite(contacts["force"]))):
            if not final:
                raise GuardStop("non-finite particle state at t = %g s" % O.time)
            return
        self._flush_passage()
        self.writer.write_frame(O.time, O.iter, particles, contacts, screen=screen, fed=st.fed)
        st.frames += 1
        st.last_frame_time = O.time
        self._perf_row(len(particles["id"]), len(contacts["id1"]))
        k = self.cfg.export.checkpoint_every_frames
        if k > 0 and st.frames % k == 0 and not final and O.iter > 0:
            self.checkpoint()

    # ---- performance log (<file>.perf.jsonl, one JSON row per frame)
    def perf_path(self):
        import os
        return os.path.splitext(self.out_path)[0] + ".perf.jsonl"

    def _perf_row(self, beads, contacts):
        """Append this frame's timings: cumulative wall time of the run (all resumed segments),
        iteration, beads, force-carrying contacts, interactions (real + potential), and, with
        O.timingEnabled, each engine's wall time since the previous row [s]."""
        if not self.cfg.export.perf_log:
            return
        O = self.O
        now = time.time()
        self.state.wall_s += now - self.wall_mark
        self.wall_mark = now
        row = {"t": O.time, "iter": O.iter, "wall_s": round(self.state.wall_s, 4), "beads": beads,
               "contacts": contacts, "interactions": len(O.interactions),
               "threads": self.cfg.time.threads, "hook_s": round(self.hook_time, 4),
               "tick_s": round(self.tick_time, 4)}
        if O.timingEnabled:
            eng = {}
            for e in O.engines:
                key = getattr(e, "label", "") or e.__class__.__name__
                ns = int(e.execTime)
                eng[key] = round((ns - self.perf_last.get(key, 0)) / 1e9, 5)
                self.perf_last[key] = ns
            row["engines_s"] = eng
        with open(self.perf_path(), "a") as fh:
            fh.write(json.dumps(row) + "\n")

    # ---- checkpoints (resume)
    def checkpoint_paths(self):
        import os
        stem = os.path.splitext(self.out_path)[0]
        return checkpoint_json(self.out_path), stem + ".ckpt.%d.yade.bin"

    def checkpoint(self):
        """O.save the scene (new name each time) and then atomically point the JSON at it; the
        JSON holds the RunState.  The previous scene file is removed afterwards."""
        import os
        O = self.O
        jpath, ypat = self.checkpoint_paths()
        ypath = ypat % O.iter
        tmp = ypath + ".tmp.yade.bin"
        O.save(tmp)
        _fsync(tmp)
        os.replace(tmp, ypath)
        old = None
        if os.path.exists(jpath):
            try:
                with open(jpath) as fh:
                    old = json.load(fh).get("scene")
            except (OSError, ValueError):
                old = None
        with open(jpath + ".tmp", "w") as fh:
            json.dump({"scene": os.path.basename(ypath), "time": O.time, "iteration": O.iter,
                       "state": json.loads(self.state.to_json()), "config": json.loads(self.cfg.to_json())}, fh)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(jpath + ".tmp", jpath)
        if old and old != os.path.basename(ypath):
            try:
                os.remove(os.path.join(os.path.dirname(jpath), old))
            except OSError:
                pass

    # ---- run
    def run(self, duration=None):
        """Run until time.duration_s (or `duration`); returns 0, or raises GuardStop / re-raises
        a hook's exception as RuntimeError with its traceback text."""
        O = self.O
        T = self.cfg.time.duration_s if duration is None else duration
        self.t_wall0 = time.time()
        self.wall_mark = self.t_wall0
        self.iter0 = O.iter
        self.last_progress = time.time()
        if self.cfg.export.perf_log:
            O.timingEnabled = True        # per-engine wall times for the perf log (cheap)
            self.perf_last = {}
            for e in O.engines:
                e.execTime = 0
        nsteps = int(math.ceil((T - O.time) / self.dt - 1e-9))
        if O.iter == 0 and self.state.frames == 0:
            self.export()                    # the initial state (t = 0)
        if nsteps > 0 and not self.error:
            O.run(nsteps, True)
        self._flush_passage()
        if self.error:
            raise RuntimeError("error in a YADE hook:\n" + self.error)
        if self.state.guard_message:
            # no frame of the blown-up state: the frames written before it are kept as they are
            self._flush_passage()
            raise GuardStop(self.state.guard_message)
        self._export(final=True)
        self.log(self.progress_line())
        return 0

    def mass_balance(self):
        st = self.state
        present = sum(1 for b in self.O.bodies if b.shape.__class__ is self.yade.wrapper.Sphere)
        return {"fed": list(st.fed), "passed": list(st.passed), "discharged": list(st.discharged),
                "present": present,
                "ok": sum(st.fed) == present + sum(st.passed) + sum(st.discharged)}


def _quiet_redirection_warning(yade):
    """With enableRedirection = False (needed: see above) YADE 2023.02a logs "updateRealBodies
    returns because enableRedirection is false - please report bug" on every run; it is the
    intended state here, so BodyContainer logs errors only (real errors still show)."""
    try:
        from yade import log
        log.setLevel("BodyContainer", log.ERROR)
    except Exception:          # older / newer YADE without the log module: keep the warning
        pass


def _fsync(path):
    """Push a file's data to the disk before it is renamed into place (power loss safety)."""
    import os
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _lookup(ids, keys):
    """Row index of each key in the sorted-or-not id array, -1 where absent (screen bodies)."""
    order = np.argsort(ids, kind="stable")
    sid = ids[order]
    k = keys.astype(np.int64)
    j = np.searchsorted(sid, k)
    j = np.minimum(j, len(sid) - 1)
    found = sid[j] == k
    return np.where(found, order[j], -1)


# ---------------------------------------------------------------- building
def materials(cfg, yade):
    """Particle and screen FrictMat ids, and the Ip2 with per-pair MatchMakers."""
    W = yade.wrapper
    m = cfg.material
    O = W.Omega()
    mp = O.materials.append(W.FrictMat(
        young=ts.young(m.particle_shear_modulus_pa, m.particle_poisson), poisson=m.particle_poisson,
        density=m.particle_density_kg_m3, frictionAngle=math.atan(m.friction_pp), label="particle"))
    ms = O.materials.append(W.FrictMat(
        young=ts.young(m.screen_shear_modulus_pa, m.screen_poisson), poisson=m.screen_poisson,
        density=m.screen_density_kg_m3, frictionAngle=math.atan(m.friction_ps), label="screen"))
    # every material pair that can touch must be listed (a missing pair aborts YADE, exit 134)
    en = W.MatchMaker(matches=((mp, mp, m.restitution_pp), (mp, ms, m.restitution_ps),
                               (ms, ms, m.restitution_ps)))
    fa = W.MatchMaker(matches=((mp, mp, math.atan(m.friction_pp)), (mp, ms, math.atan(m.friction_ps)),
                               (ms, ms, math.atan(m.friction_ps))))
    ip2 = W.Ip2_FrictMat_FrictMat_MindlinPhys(en=en, es=en, frictAngle=fa, eta=m.rolling_friction,
                                              krot=m.rolling_stiffness, label="ip2")
    return mp, ms, ip2


def mindlin_moment(m):
    """Whether YADE's Mindlin moment is on.  Off for rolling_model = cdt (Session.rolling makes
    the torques) and for eta = 0: YADE skips the plastic limit when maxBendPl = eta R = 0
    (HertzMindlin.cpp: `if (MomentMax > 0)`), so eta = 0 is an unbounded elastic rolling
    spring, not "no rolling resistance" (measured: a bead rolling at 0.05 m/s rocked to rest
    within 0.3 mm; tests/yade_drivers/rolling.py)."""
    return m.rolling_model == "mindlin" and m.rolling_friction > 0


def contact_engines(cfg, yade, ip2, verlet):
    W = yade.wrapper
    wires = cfg.screen.weave_wires == "cylinders"
    # both screen surfaces' functors, whichever the scene holds (a functor is dispatched only for
    # its shape pair); YADE orders a Box-Sphere or Facet-Sphere interaction with the screen body
    # as id1 (their goReverse swaps the order: pkg/dem/Ig2_{Box,Facet}_Sphere_ScGeom.cpp)
    bo1 = [W.Bo1_Sphere_Aabb(), W.Bo1_Facet_Aabb(), W.Bo1_Box_Aabb()]
    ig2 = [W.Ig2_Sphere_Sphere_ScGeom(), W.Ig2_Facet_Sphere_ScGeom(), W.Ig2_Box_Sphere_ScGeom()]
    if wires:      # round wires: sphere-cylinder contact, a CylScGeom-like ScGeom (ScGridCoGeom)
        bo1.append(W.Bo1_GridConnection_Aabb())
        ig2.append(W.Ig2_Sphere_GridConnection_ScGridCoGeom())
    collider = W.InsertionSortCollider(bo1, verletDist=verlet, label="collider")
    collider.avoidSelfInteractionMask = AVOID_SELF_MASK
    loop = W.InteractionLoop(ig2, [ip2],
                             [W.Law2_ScGeom_MindlinPhys_Mindlin(includeMoment=mindlin_moment(cfg.material),
                                                                label="law")],
                             label="iloop")
    return collider, loop


def wire_first_nodes(yade):
    """{GridConnection id: the id of its first node} over the scene's bodies."""
    GC = yade.wrapper.GridConnection
    return {b.id: b.shape.node1.id for b in yade.wrapper.Omega().bodies if b.shape.__class__ is GC}


def erase_wire_duplicates(yade, node1):
    """Erase the stale sphere-cylinder interactions (Session.wire_duplicates); node1 from
    wire_first_nodes.  Returns how many were erased."""
    O = yade.wrapper.Omega()
    stale = []
    for i in O.interactions.all(True):
        n = node1.get(i.id2)
        if n is None:
            continue
        g = i.geom
        # handed over (geometry last computed by the next cylinder), or flagged a duplicate of
        # another cylinder's contact (isDuplicate 1 with trueInt -1: its geometry was not updated
        # this step, pkg/common/Grid.cpp; Mindlin would apply that frozen force)
        if g.id3 != n or (g.isDuplicate and g.trueInt != i.id2):
            stale.append((i.id1, i.id2))
    for a, b in stale:
        O.interactions.erase(a, b)
    return len(stale)


def build_round_wires(polylines, radius, material, yade):
    """The round-wire deck: per polyline (m, 3) m fixed GridNodes (YADE's gridNode: mask 0, no
    bound, so they touch nothing themselves) and m - 1 GridConnection cylinders of `radius`
    between consecutive nodes, mask SCREEN_MASK, the screen's material.  The nodes of a wire are
    shared by its cylinders, so YADE's Ig2_Sphere_GridConnection_ScGridCoGeom keeps one contact
    where a sphere touches a wire at a node (a convex kink): every cylinder checks its
    neighbours through its nodes' connection lists (pkg/common/Grid.cpp).  The cylinders are
    built as yade.gridpfacet.gridConnection builds them, without its node-node interaction (the
    wire's own elasticity: not needed for a fixed wire).  Returns the cylinders' ids."""
    import math as _m
    from yade import gridpfacet, utils
    from yade.minieigenHP import Vector3
    W = yade.wrapper
    O = W.Omega()
    color = (0.6, 0.6, 0.6)
    out = []
    for line in polylines:
        nodes = [O.bodies.append(gridpfacet.gridNode(tuple(map(float, p)), radius, fixed=True,
                                                     material=material, color=color)) for p in line]
        for a, b in zip(nodes[:-1], nodes[1:]):
            n1, n2 = O.bodies[a], O.bodies[b]
            c = W.Body()
            c.shape = W.GridConnection(radius=radius, color=color)
            c.shape.node1, c.shape.node2 = n1, n2
            n1.shape.addConnection(c)
            n2.shape.addConnection(c)
            L = (n2.state.pos - n1.state.pos).norm()
            V = 0.5 * L * _m.pi * radius ** 2
            utils._commonBodySetup(c, V, Vector3(1.0, 1.0, 1.0) * (0.4 * V * radius ** 2), material,
                                   pos=n1.state.pos, dynamic=False, fixed=True)
            c.aspherical = False
            c.mask = SCREEN_MASK
            out.append(O.bodies.append(c))
    return out


def build(cfg, out_path, yade, writer=None, quiet=False, mode="w"):
    """Build the scene of `cfg` in YADE's Omega, open the run file, return the Session.

    Raises ConfigError (before touching YADE) for an unstable dt without force_dt."""
    global HOOKS
    dt, est = ts.choose_dt(cfg)
    W = yade.wrapper
    utils = yade.utils
    O = W.Omega()
    O.reset()
    sess = Session(cfg, out_path, yade, dt, est, quiet=quiet)
    lay = sess.lay
    if lay.kind != "full":
        O.periodic = True
        O.cell.setBox(*lay.cell)
        O.bodies.enableRedirection = False      # erase() in a periodic cell hangs the collider otherwise
        _quiet_redirection_warning(yade)
    mp, ms, ip2 = materials(cfg, yade)
    sess.mat_p, sess.mat_s = mp, ms
    if cfg.screen.surface in ("boxes", "flat"):
        centres, halves, n_plate = screen_boxes(cfg, lay)
        bodies = [utils.box(tuple(map(float, c)), tuple(map(float, h)), fixed=True, material=ms,
                            mask=SCREEN_MASK, color=(0.6, 0.6, 0.6)) for c, h in zip(centres, halves)]
    else:
        wires = cfg.screen.weave_wires == "cylinders"
        tris, n_plate = screen_triangles(cfg, lay, deck=not wires)
        bodies = [utils.facet([tuple(map(float, v)) for v in t], fixed=True, material=ms,
                              mask=SCREEN_MASK, color=(0.6, 0.6, 0.6)) for t in tris]
    fids = list(O.bodies.append(bodies))
    if cfg.screen.surface == "woven" and cfg.screen.weave_wires == "cylinders":
        cyl = build_round_wires(round_wires(cfg, lay), 0.5 * cfg.screen.bar_m, ms, yade)
        fids = cyl + fids            # the deck first, as the plate's facets or boxes
        n_plate = len(cyl)
    sess.screen_ids = fids
    sess.n_plate = n_plate
    ref = O.bodies[fids[0]].state.pos
    sess.state.screen_ref_id = fids[0]
    sess.state.screen_ref_pos0 = [ref[0], ref[1], ref[2]]
    collider, loop = contact_engines(cfg, yade, ip2, verlet=cfg.time.verlet_fraction * cfg.feed.d_small_m)
    v = cfg.vibration
    engines = [W.ForceResetter(), collider, loop]
    if v.method == "moving" and v.amplitude_m > 0:
        A = v.amplitude_m * sess.vib_dir
        f = v.frequency_hz
        engines.append(W.HarmonicMotionEngine(ids=fids, A=tuple(map(float, A)), f=(f, f, f),
                                              fi=(-math.pi / 2,) * 3, label="vib"))   # +a sin(wt)
        v0 = tuple(map(float, geo.screen_motion(0.0, v.amplitude_m, f, sess.vib_dir)[1]))
        for i in fids:                      # the engine sets it from the first step on
            O.bodies[i].state.vel = v0
    newton = W.NewtonIntegrator(damping=0.0, gravity=tuple(map(float, sess.g0)), label="newton")
    if v.method == "frame":
        newton.mask = SPHERE_MASK & 1          # the static screen (mask 6) is skipped
    sess.newton = newton
    engines.append(newton)
    if v.method == "frame" and v.amplitude_m > 0:
        engines.append(W.PyRunner(iterPeriod=sess.gravity_period, initRun=True, command=GRAVITY_CMD,
                                  label="sf_gravity"))
    if cfg.material.rolling_model == "cdt" and cfg.material.rolling_friction > 0:
        engines.append(W.PyRunner(iterPeriod=cfg.material.rolling_every_steps, command=ROLLING_CMD,
                                  label="sf_rolling"))
    if cfg.screen.weave_wires == "cylinders":
        engines.append(W.PyRunner(iterPeriod=cfg.guard.speed_check_steps, command=WIRES_CMD,
                                  label="sf_wires"))
    engines.append(W.PyRunner(iterPeriod=cfg.guard.check_every_steps, command=TICK_CMD, label="sf_tick"))
    if cfg.guard.check_every_steps > cfg.guard.speed_check_steps:
        engines.append(W.PyRunner(iterPeriod=cfg.guard.speed_check_steps, command=SPEED_CMD,
                                  label="sf_speed"))
    e = cfg.export
    if e.every_steps > 0:
        engines.append(W.PyRunner(iterPeriod=e.every_steps, command=EXPORT_CMD, label="sf_export"))
    else:
        engines.append(W.PyRunner(virtPeriod=e.every_s, command=EXPORT_CMD, label="sf_export"))
    O.engines = engines
    O.dt = dt
    HOOKS = sess
    # the initial bed
    if cfg.feed.initial_particles > 0:
        vols = [0.0, 0.0]
        want = []
        for _ in range(cfg.feed.initial_particles):
            s = geo.next_species(vols, cfg.feed.small_volume_fraction)
            vols[s] += sess.species[s]["radius"] ** 3
            want.append(s)
        want.sort(key=lambda s: -sess.species[s]["radius"])   # large first: random sequential
        radii = np.array([sess.species[s]["radius"] for s in want])
        period = (lay.cell_physical[0], lay.cell_physical[1], 0.0)
        pos, ok = geo.place_spheres(sess.rng, radii, lay.bed_lo, lay.bed_hi, period=period)
        v_rest = np.zeros(3)
        if v.method == "frame":      # at rest in the lab: moving with -screen velocity in its frame
            v_rest = -geo.screen_motion(0.0, v.amplitude_m, v.frequency_hz, sess.vib_dir)[1]
        sess._add_spheres([want[k] for k in np.flatnonzero(ok)], pos, v_rest)
        sess.state.placement_failures += int(len(ok) - ok.sum())
    sess.state.rng_state = sess.rng.bit_generator.state
    yade_pw = utils.PWaveTimeStep() if cfg.feed.initial_particles > 0 else est["pwave_dt"]
    est["yade_pwave_dt"] = yade_pw
    if writer is None:
        writer = schema.RunWriter(
            out_path, config=cfg.to_json(), yade_version=getattr(yade.config, "version", ""), dt=dt,
            gravity=sess.g0, screen_origin=(lay.ox, 0.0, lay.oz), screen_axes=np.eye(3),
            species=sess.species, cell=lay.cell_physical, mode=mode, xdmf=True)
    sess.writer = writer
    if mode == "w":
        import os
        if os.path.exists(sess.perf_path()):
            os.remove(sess.perf_path())       # a new run: no rows of an earlier one
    sess.log("scene %s: plate %.4g x %.4g m, %d %s (%d plate), feed %.0f /s, dt = %.4g s "
             "(%.2f x PWave %.4g s; limit %.2f x for e = %g)%s, vibration %s f = %g Hz a = %g m (%s)" % (
                 lay.kind, lay.plate_length, lay.plate_width, len(fids), cfg.screen.surface, n_plate,
                 lay.rate, dt,
                 dt / est["pwave_dt"], est["pwave_dt"], est["limit_factor"], est["restitution_min"],
                 " FORCED above the limit" if est.get("forced") else "", v.direction, v.frequency_hz,
                 v.amplitude_m, v.method))
    return sess


def resume(cfg, out_path, yade, quiet=False):
    """Continue the run in out_path from its last checkpoint: O.load the scene, restore the
    RunState, reopen the file (mode 'a') and drop the frames and passage rows written after
    the checkpoint.  Returns the Session (then call .run()).  Raises ConfigError when there is
    no checkpoint or the configuration differs from the run's (other than duration/threads)."""
    global HOOKS
    import os
    from .config import ConfigError
    dt, est = ts.choose_dt(cfg)
    sess = Session(cfg, out_path, yade, dt, est, quiet=quiet)
    jpath, _ = sess.checkpoint_paths()
    if not os.path.exists(jpath):
        raise ConfigError("--resume: no checkpoint %s (export.checkpoint_every_frames = %d); "
                          "the run cannot be continued" % (jpath, cfg.export.checkpoint_every_frames))
    try:
        with open(jpath) as fh:
            ck = json.load(fh)
        scene_file = os.path.join(os.path.dirname(jpath), ck["scene"])
    except (OSError, ValueError, KeyError, TypeError) as e:
        raise ConfigError("--resume: the checkpoint %s is unreadable (%s)" % (jpath, e)) from None
    if not os.path.exists(scene_file):
        raise ConfigError("--resume: the checkpoint %s names the saved scene %s, which is missing"
                          % (jpath, scene_file))
    diff = config_difference(ck["config"], json.loads(cfg.to_json()))
    if diff is not None:
        raise ConfigError("--resume: the configuration differs from the run's in %s; only "
                          "time.duration_s and time.threads may change" % diff)
    w = reopen_for_resume(out_path, sess.perf_path(), ck["time"])
    O = yade.wrapper.Omega()
    O.load(scene_file)
    if O.periodic:
        O.bodies.enableRedirection = False
        _quiet_redirection_warning(yade)
    # The checkpoint was saved by the export PyRunner, the last engine, in the middle of step
    # `iteration`: every engine of that step had run, only iter/time were not advanced yet.
    # Finish that step without running any engine, else it would be integrated twice.
    if O.iter == ck["iteration"] and O.engines and O.engines[-1].label == "sf_export":
        dead = [e.dead for e in O.engines]
        for e in O.engines:
            e.dead = True
        O.step()
        for e, d in zip(O.engines, dead):
            e.dead = d
    sess.state = RunState(**ck["state"])
    sess.rng.bit_generator.state = sess.state.rng_state
    sess.mat_p = [i for i, m in enumerate(O.materials) if m.label == "particle"][0]
    sess.newton = [e for e in O.engines if getattr(e, "label", "") == "newton"][0]
    sess.writer = w
    sess.state.frames = w.next_index
    HOOKS = sess
    sess.log("resumed %s at t = %.6g s (iteration %d) from %s" % (
        out_path, ck["time"], ck["iteration"], ck["scene"]))
    return sess
