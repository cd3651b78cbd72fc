#!/usr/bin/env python
"""A performance model of the scalable u-solve (CG + smoothed-aggregation AMG), per
staggered iteration, extrapolated from this machine's measurements to 64-1024 cluster ranks
(issue 17, item 5).

What one CG iteration costs on p ranks, for n u-dofs (a 2D P1 mesh, ``nnz_per_dof``
nonzeros per row):

* compute: one MatMult plus one V-cycle, ``(1 + vcycle) * nnz / p * t_nz`` (``vcycle``: the
  V-cycle's cost in fine-grid MatMults, measured; ``t_nz``: seconds per nonzero of a
  MatMult, measured by scripts/bench/concurrency.py);
* halo exchanges: ``halos_per_level`` per AMG level (smoother MatMults, residual,
  restriction, prolongation) plus one for the fine MatMult, each ``neighbours`` messages of
  ``alpha + bytes * beta``; a level of n_l dofs on p ranks has a subdomain of n_l / p dofs
  whose boundary holds about ``4 sqrt(n_l / (2 p))`` vertices of 2 dofs (square
  subdomains), 8 bytes each; levels shrink by ``coarsening`` until ``coarse_dofs``, which
  is solved redundantly after an allgather (``alpha log2 p + coarse_dofs * 8 * beta``);
* reductions: two allreduces (the CG inner products), ``alpha log2 p`` each.

Per staggered iteration: ``newton`` Newton steps, each one assembly (``t_assembly`` per
dof, perfectly parallel), one AMG set-up (``setup`` fine MatMults worth of compute; halo
traffic neglected) and ``its(p)`` CG iterations, ``its(p) = its1 * (1 + growth * log2 p)``
(the measured growth of the iteration count with ranks; 0 = independent of p), times
``1 + growth_n max(log2(n / n1), 0)`` (its growth with size, per doubling of the dofs; no
fewer iterations below n1).

Assumptions (stated with every table): a network of latency ``alpha`` and inverse bandwidth
``beta`` (defaults 2 us and 0.1 ns/byte: an InfiniBand EDR/HDR cluster), one rank per core,
no overlap of communication with computation, memory bandwidth per core as measured here
(the cluster's node may give less per core when all cores stream), subdomains that are
squares, the damage solve neglected (CG + Jacobi on about a quarter as many dofs: under 2 %
of one AMG u-solve at 1.15M u-dofs).

Prints two markdown tables: strong scaling (``--n`` dofs in all) and weak scaling (``--n-per-rank``
dofs per rank), time per staggered iteration, parallel efficiency and the communication
share, for ``--ranks``.
"""
from __future__ import annotations

import argparse
import math
import sys
from dataclasses import dataclass, fields


@dataclass
class Machine:
    """The defaults are GAMG's inputs measured on this machine (docs/bench/performance_model.md,
    2026-12-17: the 1500-fiber RVE, 1.15M u-dofs, intact, alone on the machine)."""
    t_nz: float = 2.6e-9            # s per nonzero of a MatMult (986k-dof u-operator, 1 core)
    nnz_per_dof: float = 14.0       # 9.16M nonzeros / 655 988 rows
    vcycle: float = 6.2             # one V-cycle in fine MatMults (0.303 s per CG iteration)
    setup: float = 93.0             # one AMG set-up in fine MatMults (3.9 s)
    t_assembly: float = 5.0e-7      # s per u-dof of one Newton step's assembly
    alpha: float = 2.0e-6           # s, network latency
    beta: float = 1.0e-10           # s per byte (10 GB/s)
    neighbours: int = 6             # messages per halo exchange
    halos_per_level: int = 6
    coarsening: float = 8.0         # dofs ratio between AMG levels
    coarse_dofs: int = 2000
    its1: float = 119.0             # CG iterations per Newton step on 1 rank at n1 dofs
    growth: float = 0.05            # its = its1 (1 + growth log2 p) (1 + growth_n log2(n / n1))
    growth_n: float = 0.03
    n1: float = 1.15e6              # the u-dofs at which its1 was measured
    newton: float = 7.7             # Newton steps per staggered iteration (rve-tension)


def levels(n: float, m: Machine) -> list:
    """Dofs of the AMG levels, fine to coarse (the coarse level is the last)."""
    out = [n]
    while out[-1] > m.coarse_dofs and len(out) < 30:
        out.append(out[-1] / m.coarsening)
    return out


def halo_time(n_level: float, p: int, m: Machine) -> float:
    if p == 1:
        return 0.0
    local = max(n_level / p, 1.0)
    boundary_bytes = 4.0 * math.sqrt(local / 2.0) * 2 * 8   # vertices x 2 dofs x 8 bytes
    # sends and receives overlap: the subdomain's boundary once, in `neighbours` messages
    return m.neighbours * m.alpha + boundary_bytes * m.beta


def cg_iteration(n: float, p: int, m: Machine) -> dict:
    """Seconds of one CG iteration on p ranks: compute, halo, reductions, coarse solve."""
    compute = (1.0 + m.vcycle) * m.nnz_per_dof * n / p * m.t_nz
    lv = levels(n, m)
    halo = halo_time(n, p, m) + sum(m.halos_per_level * halo_time(nl, p, m) for nl in lv[:-1])
    logp = math.log2(p) if p > 1 else 0.0
    reductions = 2.0 * m.alpha * logp
    coarse = (m.alpha * logp + lv[-1] * 8 * m.beta) if p > 1 else 0.0
    return {"compute": compute, "halo": halo, "reductions": reductions, "coarse": coarse}


def iterations(n: float, p: int, m: Machine) -> float:
    """CG iterations per Newton step: its1 at n1 dofs on 1 rank, growing by `growth` per
    doubling of the ranks and `growth_n` per doubling of the dofs."""
    by_p = 1.0 + m.growth * (math.log2(p) if p > 1 else 0.0)
    by_n = 1.0 + m.growth_n * max(math.log2(n / m.n1), 0.0)
    return m.its1 * by_p * by_n


def staggered_iteration(n: float, p: int, m: Machine) -> dict:
    """Seconds of one staggered iteration (its u-solve) on p ranks, and its parts."""
    it = cg_iteration(n, p, m)
    its = iterations(n, p, m)
    per_newton_fixed = n / p * m.t_assembly + m.setup * m.nnz_per_dof * n / p * m.t_nz
    comm = its * (it["halo"] + it["reductions"] + it["coarse"])
    total = m.newton * (per_newton_fixed + its * sum(it.values()))
    return {"total": total, "comm_share": m.newton * comm / total, "its": its}


def scaling(dofs, ranks, m: Machine) -> list:
    """Rows per rank count p for `dofs(p)` u-dofs on p ranks: speed-up is the work rate
    over 1 rank's, (t1 * dofs(p) / dofs(1)) / t_p, and efficiency the speed-up over p."""
    t1 = staggered_iteration(dofs(1), 1, m)["total"]
    rows = []
    for p in ranks:
        n = dofs(p)
        r = staggered_iteration(n, p, m)
        speedup = t1 * n / dofs(1) / r["total"]
        rows.append({"p": p, "n": n, "t": r["total"], "speedup": speedup,
                     "efficiency": speedup / p, "comm": r["comm_share"], "its": r["its"]})
    return rows


def strong(n: float, ranks, m: Machine) -> list:
    return scaling(lambda p: n, ranks, m)


def weak(n_per_rank: float, ranks, m: Machine) -> list:
    return scaling(lambda p: n_per_rank * p, ranks, m)


def markdown(rows, title: str) -> str:
    out = [f"\n**{title}**\n", "| ranks | u-dofs | CG its | s per staggered iteration | "
           "speed-up | efficiency | communication |", "|---|---|---|---|---|---|---|"]
    for r in rows:
        out.append(f"| {r['p']} | {r['n']:.3g} | {r['its']:.0f} | {r['t']:.4g} | "
                   f"{r['speedup']:.1f} | {r['efficiency']:.2f} | {100 * r['comm']:.0f} % |")
    return "\n".join(out) + "\n"


def parse_args(argv):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--n", type=float, default=4e6, help="strong scaling: u-dofs in all (4e6)")
    p.add_argument("--n-per-rank", type=float, default=1e5,
                   help="weak scaling: u-dofs per rank (1e5)")
    p.add_argument("--ranks", default="1,2,4,16,64,256,1024", help="rank counts")
    for f in fields(Machine):
        p.add_argument("--" + f.name.replace("_", "-"), type=type(f.default), default=f.default,
                       help=f"(default {f.default})")
    args = p.parse_args(argv)
    raw = args.ranks
    try:
        args.ranks = [int(r) for r in raw.split(",") if r]
    except ValueError:
        p.error(f"--ranks {raw}: comma-separated positive integers")
    if not args.ranks or min(args.ranks) < 1:
        p.error(f"--ranks {raw}: comma-separated positive integers")
    for f in fields(Machine):
        v = getattr(args, f.name)
        if not math.isfinite(v) or v < 0 or (v == 0 and f.name not in (
                "growth", "growth_n", "setup", "t_assembly", "alpha", "beta")):
            p.error(f"--{f.name.replace('_', '-')} {v}: must be positive")
    if args.coarsening <= 1:
        p.error(f"--coarsening {args.coarsening}: must be > 1")
    for name in ("n", "n_per_rank"):
        v = getattr(args, name)
        if not (math.isfinite(v) and v > 0):
            p.error(f"--{name.replace('_', '-')} {v}: must be positive")
    return args


def main(argv=None):
    args = parse_args(sys.argv[1:] if argv is None else argv)
    m = Machine(**{f.name: getattr(args, f.name) for f in fields(Machine)})
    print("model inputs: " + ", ".join(f"{f.name} {getattr(m, f.name):g}" for f in fields(Machine)))
    print(markdown(strong(args.n, args.ranks, m), f"Strong scaling, {args.n:.3g} u-dofs"))
    print(markdown(weak(args.n_per_rank, args.ranks, m),
                   f"Weak scaling, {args.n_per_rank:.3g} u-dofs per rank"))


if __name__ == "__main__":
    main()
