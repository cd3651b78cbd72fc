"""One run of a scene: the load-stepping loop, its key events, and the outputs it feeds.

The loop owns no files: it hands each accepted step to the writers of pfpetsc/output
(history.csv, interface.csv, fields.xdmf/h5, checkpoint) and, at the end, writes
summary.json and asks pfpetsc/post for the plots.

Key events (fields and interface.csv are written at each, besides every `output.every`
steps): onset (the step in which the first interface point broke), peak (the step of the
largest stress_x, written once the stress has fallen below it), kink (the first step in
which the bulk damage next to the interface reached 0.95: the crack has left the
interface), end.

A step is "unstable" when interface points broke in it or the stress fell by more than
UNSTABLE_DROP within it: energy is then released faster than it is dissipated and the
quasi-static energy balance does not close over that step (see energy.py).
"""
from __future__ import annotations

import json
import os
import sys
import time

from mpi4py import MPI
from petsc4py import PETSc

from ..mesh.build import mesh_summary
from ..output.checkpoint import CheckpointError, read_checkpoint, write_checkpoint
from ..output.gather import serial_counts
from ..output.history import HistoryWriter
from ..output.interface_csv import InterfaceWriter
from ..solvers import profiling
from ..solvers.profiling import phase, stage
from ..solvers.stepping import LoadStepper, StepControl, StopRun
from .simulation import Simulation

CHECKPOINT_DIR = "checkpoint"
UNSTABLE_DROP = 0.02


def new_loop_state() -> dict:
    return {"step": 0, "strain": 0.0, "peak": [0.0, 0.0, 0], "onset": None,
            "last_intact": None, "theta_d": None, "theta_k": None, "events": {},
            "inc": None, "onset_found": False, "retries": 0, "fields_written": 0,
            "written_steps": [], "written_events": [], "work": 0.0, "wall_before": 0.0,
            "stable_error_max": 0.0,
            "unstable_loss": 0.0, "totals": {"staggered": 0, "newton": 0, "linear": 0},
            "prev_stress": 0.0, "prev_energy": 0.0}


class _Say:
    def __init__(self, rank: int, verbosity: int):
        self.on = rank == 0 and verbosity > 0
        self.verbose = rank == 0 and verbosity > 1

    def __call__(self, *a):
        if self.on:
            print(*a, flush=True)

    def detail(self, msg):
        if self.verbose:
            print(f"  {msg}", flush=True)


def _point_fields(sim) -> dict:
    """Per-point interface state, (nc, 2) local arrays (interface.csv and fields)."""
    d = sim.disp
    gn, gt, db, res = d.coh.response(d.u, d.d, d.broken, d.closed)
    ang, _, fib = sim.interface_angles()
    xy = d.coh.points
    nc = len(d.broken)
    return {"x": xy[..., 0], "y": xy[..., 1], "angle_deg": ang.reshape(nc, 2),
            "gn": gn, "gt": gt, "tn": res.tn.reshape(nc, 2), "tt": res.tt.reshape(nc, 2),
            "dbar": db, "criterion": res.crit.reshape(nc, 2), "broken": d.broken.copy(),
            "closed": d.closed.copy(), "fiber": fib.reshape(nc, 2)[:, 0]}


def _payload(sim) -> dict:
    """Local copies of what a field write needs (kept one step for the delayed peak)."""
    d = sim.disp
    vf = {"displacement": d.V.vertex_values(d.u)}
    if sim.dmg is not None:
        vf["damage"] = sim.dmg.D.vertex_values(d.d)
    pts = _point_fields(sim)
    ifl = {"broken": d.broken.astype(float), "tn": pts["tn"], "tt": pts["tt"],
           "gn": pts["gn"], "gt": pts["gt"]}
    return {"vertex": vf, "interface": ifl, "points": pts}


def run_scene(scene, out_dir, restart: bool = False, verbosity: int = 1, comm=None) -> int:
    """The main job. 0: finished (max strain or stress drop), 1: stopped early (step
    below the minimum; results so far kept), 2: cannot restart."""
    comm = PETSc.COMM_WORLD if comm is None else comm
    mc = comm.tompi4py()
    rank = comm.getRank()
    out_dir = str(out_dir)
    t_start = time.perf_counter()
    say = _Say(rank, verbosity)
    profiling.reset()
    g = scene.get

    with stage("setup"):
        sim = Simulation(scene, comm)
    counts = serial_counts(sim.lm)
    ckdir = os.path.join(out_dir, CHECKPOINT_DIR)
    loop = new_loop_state()
    if restart:
        snap, saved, err = None, None, ""
        if rank == 0:
            try:
                snap, saved = read_checkpoint(ckdir, counts)
            except (CheckpointError, OSError, KeyError) as e:
                err = str(e)
        err = mc.bcast(err, root=0)
        if err:
            if rank == 0:
                print(f"pfpetsc run: cannot restart: {err}", file=sys.stderr, flush=True)
            return 2
        loop.update(mc.bcast(saved, root=0))
        sim.load_snapshot(snap)
        sim.ledger.reset(loop["work"])
        say(f"pfpetsc run: restarting from step {loop['step']} (strain {loop['strain']:.6g}) "
            f"of {out_dir}")
    elif rank == 0:
        os.makedirs(out_dir, exist_ok=True)
        with open(os.path.join(out_dir, "scene.toml"), "w") as f:
            f.write(scene.to_toml() if hasattr(scene, "to_toml") else "")

    dofs = {k: sp.global_size for k, sp in sim.disp.spaces.items()}
    dofs.setdefault("damage", 0)
    msum = mesh_summary(sim.lm, dofs)
    say(f"pfpetsc: {msum['vertices']} vertices, {sum(msum['cells'].values())} triangles, "
        f"{msum['cohesive_cells']} cohesive cells, dofs {dofs}, {msum['ranks']} rank(s)")

    from ..output.xdmf import FieldWriter, write_mesh
    write_fields_on = g("output.fields") is not False
    resume = loop["step"] if restart else None
    with phase("output"):
        if not restart:
            write_mesh(sim.lm, os.path.join(out_dir, "mesh"))
        fields = FieldWriter(sim.lm, os.path.join(out_dir, "fields"),
                             resume=loop["fields_written"] if restart else None) \
            if write_fields_on else None
        history = HistoryWriter(os.path.join(out_dir, "history.csv"), rank, resume_step=resume)
        iface = InterfaceWriter(sim.lm, os.path.join(out_dir, "interface.csv"),
                                resume_step=resume)

    ctl = StepControl(initial=float(g("loading.initial_step") or 2e-4),
                      minimum=float(g("loading.min_step") or 1e-7),
                      maximum=float(g("loading.max_step") or 1e-3))
    refine = g("loading.onset_refine") is not False
    onset_tol = float(g("loading.onset_tol") or 1e-3)
    stepper = LoadStepper(ctl, sim.save, sim.restore, sim.step,
                          predict_onset=sim.predict_onset if refine else None,
                          onset_tol=onset_tol, log=say.detail,
                          locate_onset=(lambda lo, hi, st: sim.locate_onset(lo, hi, st, onset_tol))
                          if refine else None)
    if loop["inc"] is not None:
        stepper.inc = float(loop["inc"])
    stepper.onset_found = bool(loop["onset_found"])
    stepper.retries = int(loop["retries"])
    stepper.skip_locate = bool(loop.get("skip_locate", False))
    stepper.located_failed = loop.get("located_failed")
    max_strain = float(g("loading.max_strain") or 0.03)
    stop_drop = float(g("loading.stop_drop") or 0.7)
    every = int(g("output.every") or 10)
    ck_every = int(g("output.checkpoint_every") or 5)
    prev_payload = None
    stop_reason, ok = "max_strain", True

    def write_out(step, strain_x, stress_x, payload, events):
        if step in loop["written_steps"]:
            i = loop["written_steps"].index(step)
            if events and fields is not None:   # written already: add the event names
                old = loop["written_events"][i]
                loop["written_events"][i] = ",".join(filter(None, [old] + list(events)))
                fields.tag(i, {"events": loop["written_events"][i]})
            return
        with phase("output"):
            if fields is not None:
                fields.write(strain_x, vertex_fields=payload["vertex"],
                             interface_fields=payload["interface"],
                             attrs={"step": step, "stress_x": stress_x,
                                    "events": ",".join(events)})
                loop["fields_written"] = fields.n_steps
            iface.write(step, strain_x, payload["points"])
        loop["written_steps"].append(step)
        loop["written_events"].append(",".join(events))

    def checkpoint():
        loop["inc"] = stepper.inc
        loop["onset_found"] = stepper.onset_found
        loop["retries"] = stepper.retries
        loop["skip_locate"] = stepper.skip_locate
        loop["located_failed"] = stepper.located_failed
        loop["work"] = sim.ledger.work
        loop["wall_before_now"] = loop["wall_before"] + time.perf_counter() - t_start
        with phase("checkpoint"):
            snap = sim.snapshot()
            sim.fresh_preconditioners()
            err = ""
            if rank == 0:
                try:
                    saved = dict(loop)
                    saved["wall_before"] = saved.pop("wall_before_now")
                    write_checkpoint(ckdir, snap, saved, counts)
                except OSError as e:
                    err = str(e)
            err = mc.bcast(err, root=0)
            if err:
                raise RuntimeError(f"checkpoint: {err}")

    def mark(name, step):
        loop["events"].setdefault(name, step)

    with stage("stepping"):
        row = None
        ls_seen = _linesearch_counts(sim.disp.solver)
        while loop["strain"] < max_strain * (1 - 1e-12):
            try:
                target, st = stepper.advance(loop["strain"], cap=max_strain - loop["strain"])
            except StopRun as e:
                if rank == 0:   # also in quiet mode: the run did not reach its end
                    print(f"pfpetsc run: stopped: {e}", file=sys.stderr, flush=True)
                stop_reason, ok = "min_step", False
                break
            sim.accept()
            loop["strain"] = target
            loop["step"] += 1
            step = loop["step"]
            sx, sy = sim.disp.average_stresses()
            ex, ey = sim.disp.strains()
            en = sim.energies()
            dmax = sim.dmg.max_damage() if sim.dmg is not None else 0.0
            e_sum = en["elastic"] + en["interface_stored"] + en["bulk_fracture"] + \
                en["interface_dissipated"]
            dw = en["external_work"] - loop["work"]
            step_err = (dw - (e_sum - loop["prev_energy"])) / en["external_work"] \
                if en["external_work"] > 0 else 0.0
            unstable = bool(st.broken_new) or sx < (1.0 - UNSTABLE_DROP) * loop["prev_stress"]
            if unstable:
                loop["unstable_loss"] += dw - (e_sum - loop["prev_energy"])
            else:
                loop["stable_error_max"] = max(loop["stable_error_max"], abs(step_err))
            loop["work"] = en["external_work"]
            loop["prev_energy"] = e_sum
            for k in ("staggered", "newton", "linear"):
                loop["totals"][k] += int(getattr(st, k))
            ls_now = _linesearch_counts(sim.disp.solver)
            for k, v in ls_now.items():
                loop["totals"][k] = loop["totals"].get(k, 0) + v - ls_seen.get(k, 0)
            ls_seen = ls_now
            events = []
            if st.broken_new and loop["onset"] is None:
                # the located onset if there is one: below the crossing step's strain
                # when the step to the located onset failed and a plain step crossed
                loop["onset"] = {"step": step, "strain": stepper.onset_load(ex),
                                 "crossed_at": ex, "stress_drop_to": sx}
                loop["onset_located"] = stepper.onset_located is not None
                loop["theta_d"] = sim.debond_angle()
                mark("onset", step)
                events.append("onset")
            if loop["onset"] is None:
                loop["last_intact"] = [ex, sx]
            if loop["theta_k"] is None:
                loop["theta_k"] = sim.kink_angle()
                if loop["theta_k"] is not None:
                    mark("kink", step)
                    events.append("kink")
            bf = sim.disp.broken_fraction()
            wall = loop["wall_before"] + time.perf_counter() - t_start
            row = {"step": step, "delta_x": sim.disp.delta, "strain_x": ex, "stress_x": sx,
                   "strain_y": ey, "stress_y": sy, "energy_elastic": en["elastic"],
                   "energy_interface_stored": en["interface_stored"],
                   "energy_bulk_fracture": en["bulk_fracture"],
                   "energy_interface_dissipated": en["interface_dissipated"],
                   "external_work": en["external_work"],
                   "energy_balance_error": en["balance_error"], "step_balance_error": step_err,
                   "unstable": unstable, "staggered": st.staggered, "newton": st.newton,
                   "linear": st.linear, "damage_its": st.damage_its,
                   "failure_passes": len(st.failure_passes), "broken_new": st.broken_new,
                   "broken_fraction": bf, "max_damage": dmax, "increment": stepper.last_increment,
                   "retries": stepper.retries, "converged": st.converged,
                   "wall_time_s": round(wall, 3)}
            with phase("output"):
                history(row)
            # peak: written once the stress has come down from it (one step late)
            pk = loop["peak"]
            if sx < pk[0] and pk[2] == step - 1 and prev_payload is not None:
                write_out(pk[2], prev_payload["strain"], pk[0], prev_payload["data"], ["peak"])
            if sx > pk[0]:
                loop["peak"] = [sx, ex, step]
            else:
                loop["events"]["peak"] = loop["peak"][2]
            payload = _payload(sim)
            if step % every == 0 or events:
                write_out(step, ex, sx, payload, events)
            prev_payload = {"strain": ex, "data": payload}
            loop["prev_stress"] = sx
            eta = wall / max(loop["strain"], 1e-300) * (max_strain - loop["strain"])
            say(f"step {step:4d}  strain {ex:.4e}  stress {sx:9.4f}  stag {st.staggered:4d}  "
                f"broken {bf:6.1%}  dmax {dmax:.3f}  t {wall:7.1f}s  left ~{eta:6.0f}s"
                + (f"  [{', '.join(events)}]" if events else ""))
            if step % ck_every == 0:
                checkpoint()
            if loop["onset"] is not None and loop["peak"][0] > 0 and \
                    sx < (1.0 - stop_drop) * loop["peak"][0] and loop["strain"] > loop["peak"][1]:
                stop_reason = "stress_drop"
                break

    if row is not None:
        loop["events"]["peak"] = loop["peak"][2]
        loop["events"]["end"] = loop["step"]
        payload = _payload(sim)
        events = ["end"] + (["peak"] if loop["peak"][2] == loop["step"] else [])
        write_out(loop["step"], row["strain_x"], row["stress_x"], payload, events)
    checkpoint()
    with phase("output"):
        if fields is not None:
            fields.close()
        history.close()
        iface.close()

    summary = build_summary(scene, sim, loop, dofs, msum, stop_reason, ok,
                            loop["wall_before"] + time.perf_counter() - t_start, stepper)
    if rank == 0:
        with open(os.path.join(out_dir, "summary.json"), "w") as f:
            json.dump(summary, f, indent=2, default=float)
        if g("output.plots") is not False:
            try:
                from ..post.report import make_plots
                make_plots(out_dir)
            except Exception as e:  # plots are a convenience: never lose a run over them
                print(f"pfpetsc run: warning: plots not made: {type(e).__name__}: {e}",
                      flush=True)
        on = summary["onset_stress"]
        print(f"pfpetsc run: {loop['step']} steps, onset stress "
              f"{'-' if on is None else f'{on:.4g} MPa'}, peak {summary['peak_stress']:.4g} "
              f"MPa at strain {summary['peak_strain']:.4g}, debond {_deg(loop['theta_d'])}, "
              f"kink {_deg(loop['theta_k'])}; {summary['wall_time_s']:.1f} s; results in "
              f"{out_dir}", flush=True)
    return 0 if ok else 1


def _deg(a):
    return "-" if a is None else f"{a:.1f} deg"


def onset_stress(loop) -> float | None:
    """The intact-branch stress at the onset strain: the response is linear before the
    first failure, so the last intact step's secant extrapolates exactly."""
    on, li = loop["onset"], loop["last_intact"]
    if on is None or li is None or li[0] <= 0:
        return None
    return li[1] / li[0] * on["strain"]


def peak_of(loop) -> tuple:
    """(stress, strain) of the peak: the largest accepted stress_x, or the onset stress at
    the onset strain when larger (the intact branch reaches it at the failure load; the
    step that breaks the interface already ends below it)."""
    peak = (loop["peak"][0], loop["peak"][1])
    os_ = onset_stress(loop)
    if os_ is not None and os_ > peak[0]:
        peak = (os_, loop["onset"]["strain"])
    return peak


def build_summary(scene, sim, loop, dofs, msum, stop_reason, ok, wall, stepper) -> dict:
    on = loop["onset"]
    peak = peak_of(loop)
    en = sim.energies()
    mc = sim.comm.tompi4py()
    phases = profiling.report()
    # the slowest rank's time per phase (the one the others waited for)
    phases = {k: {"time_s": mc.allreduce(v["time_s"], op=MPI.MAX), "calls": v["calls"]}
              for k, v in sorted(phases.items())}
    return {
        "scene": scene.to_dict() if hasattr(scene, "to_dict") else None,
        "ranks": sim.comm.getSize(), "dofs": dofs, "steps": loop["step"],
        "wall_time_s": round(wall, 3),
        "onset_strain": on["strain"] if on else None, "onset_stress": onset_stress(loop),
        "onset_stress_after_drop": on["stress_drop_to"] if on else None,
        # False: the onset was not located (a step to the predicted onset failed first,
        # or location is off), so it is only known within the step that crossed it
        "onset_located": loop.get("onset_located"),
        # the strain of the step in which the first interface points broke: the onset
        # strain itself, unless the step to the located onset failed (then higher)
        "onset_crossed_strain": on.get("crossed_at", on["strain"]) if on else None,
        "peak_stress": peak[0], "peak_strain": peak[1],
        "debond_angle_deg": loop["theta_d"], "kink_angle_deg": loop["theta_k"],
        "events": {k: int(v) for k, v in loop["events"].items()},
        "stop_reason": stop_reason, "completed": ok,
        "energies": en,
        "energy_balance": {"stable_step_error_max": loop["stable_error_max"],
                           "released_in_unstable_steps": loop["unstable_loss"]},
        "iterations": dict(loop["totals"], step_retries=stepper.retries),
        "time_per_phase": phases,
        "mesh": msum,
        "version": _version(),
        "date": time.strftime("%Y-%m-%d %H:%M:%S"),
    }


def _linesearch_counts(solver) -> dict:
    """Newton steps the energy line search shortened, the residuals it spent on them and
    the searches that ended without meeting the curvature condition, counted by this
    process (the run's totals add their increments per step, so they survive restarts)."""
    ls = solver.linesearch
    if ls is None:
        return {}
    return {"u_steps_shortened": ls.stats["shortened"],
            "u_linesearch_residuals": ls.stats["extra_residuals"],
            "u_linesearch_unresolved": ls.stats["unresolved"]}


def _version() -> str:
    from .. import __version__
    return __version__
