"""summary.json: the record of a run (docs: README, "Outputs of pfpetsc run")."""
from __future__ import annotations

import resource
import sys
import time
from dataclasses import asdict

from mpi4py import MPI

from ..solvers import profiling


def results_summary(r, steps: int, geometry_fibers=()) -> dict:
    """The result keys of summary.json from the events' `Results` (shared with `pfpetsc
    report`, which rebuilds them from history.csv)."""
    on = r.onset
    peak = r.peak_of()
    fibers = []
    for i, f in enumerate(r.fibers):
        entry = {"index": i}
        if i < len(geometry_fibers):
            g = geometry_fibers[i]
            entry.update(x=g[0], y=g[1], radius=g[2])
        entry.update(asdict(f))
        fibers.append(entry)
    return {
        "steps": steps,
        "onset_strain": on["strain"] if on else None, "onset_stress": r.onset_stress(),
        "onset_stress_after_drop": on["stress_drop_to"] if on else None,
        # False: the onset was not located (a step to the predicted onset failed first,
        # or location is off), so it is only known within the step that crossed it
        "onset_located": on["located"] if on else None,
        # the strain of the step in which the first interface points broke: the onset
        # strain itself, unless the step to the located onset failed (then higher)
        "onset_crossed_strain": on["crossed_at"] if on else None,
        "peak_stress": peak[0], "peak_strain": peak[1],
        "debond_angle_deg": r.theta_d, "kink_angle_deg": r.theta_k,
        "events": {k: int(v) for k, v in r.events.items()},
        "fibers": fibers,
    }


def build_summary(run) -> dict:
    """Collective (the time per phase is the slowest rank's)."""
    st, sim = run.state, run.sim
    mc = sim.comm.tompi4py()
    phases = {k: {"time_s": mc.allreduce(v["time_s"], op=MPI.MAX), "calls": v["calls"]}
              for k, v in sorted(profiling.report().items())}
    out = {"scene": run.params.echo(), "ranks": sim.comm.getSize(),
           "dofs": run.mesh_summary["dofs"], "wall_time_s": round(run.wall_time(), 3)}
    out.update(results_summary(st.results, st.step, [f[:3] for f in sim.lm.fibers]))
    ids = sim.lm.fiber_ids
    if ids is not None:
        # an RVE: each entry of "fibers" is an image of the packing's fiber packing_fiber;
        # the fibers whose interface broke in the onset step
        for entry in out["fibers"]:
            entry["packing_fiber"] = int(ids[entry["index"]])
        on = st.results.events.get("onset")
        out["onset_fibers"] = sorted({e["packing_fiber"] for e in out["fibers"]
                                      if on is not None and e["onset_step"] == on})
    out.update({
        "stop_reason": st.stop_reason, "completed": st.completed,
        # the largest decrease of the load between accepted steps (a traced snap-back)
        "snapback": float(getattr(run.path, "snapback", 0.0)),
        # steps whose load the bulk dissipation fixed, and interface events
        "dissipation_steps": int(getattr(run.path, "bulk_steps", 0)),
        "interface_events": int(getattr(run.path, "events", 0)),
        "energies": {k: v for k, v in sim.energies().items() if k != "accounted"},
        "energy_balance": {"stable_step_error_max": st.energy.stable_error_max,
                           "released_in_unstable_steps": st.energy.unstable_loss},
        "iterations": dict(asdict(st.totals), step_retries=run.controller.retries),
        "time_per_phase": phases,
        "mesh": run.mesh_summary,
        "memory": memory_summary(mc, run.mesh_summary),
        "version": _version(),
        "date": time.strftime("%Y-%m-%d %H:%M:%S"),
    })
    return out


def _status_kib(field: str):
    """A "VmXXX:" line of /proc/self/status in KiB, None where there is none (not Linux)."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith(field + ":"):
                    return int(line.split()[1])
    except (OSError, ValueError, IndexError):
        pass
    return None


def reset_peak_rss() -> None:
    """Start this process's peak resident set afresh (Linux: /proc/self/clear_refs "5"),
    so a run inside a longer process (tests, scripts) records its own peak. No-op where
    that is not possible."""
    try:
        with open("/proc/self/clear_refs", "w") as f:
            f.write("5")
    except OSError:
        pass


def peak_rss_mib() -> float:
    """This process's peak resident set since it started or since `reset_peak_rss`, MiB.
    Linux: VmHWM of this process's memory map. getrusage's ru_maxrss is only the fallback:
    it keeps the peak of the process this one was exec'd from (a 300 MiB parent
    shows through) and is never reset."""
    kib = _status_kib("VmHWM")
    if kib is not None:
        return kib / 1024.0
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return peak / (1024.0 ** 2 if sys.platform == "darwin" else 1024.0)


def memory_summary(mc, mesh: dict) -> dict:
    """Collective: the peak resident sets of the ranks since the run started (largest and
    sum; a restarted run: since the restart), and the sum per cell (triangles and cohesive
    cells). The largest rank sizes a cluster job's memory per task (rank 0 also builds the
    serial mesh); the sum per cell is the figure to compare between sizes."""
    mine = peak_rss_mib()
    largest, total = mc.allreduce(mine, op=MPI.MAX), mc.allreduce(mine, op=MPI.SUM)
    cells = mesh.get("cells")
    n = (sum(int(v) for v in cells.values()) if isinstance(cells, dict) else int(cells or 0)) \
        + int(mesh.get("cohesive_cells") or 0)
    return {"peak_rss_mib_max_rank": round(largest, 1), "peak_rss_mib_all_ranks": round(total, 1),
            "kib_per_cell": round(total * 1024.0 / n, 3) if n else None}


def _version() -> str:
    from .. import __version__
    return __version__
