#!/bin/bash
# Strong- and weak-scaling campaign of periodic RVEs for a SLURM cluster.
#
#   scripts/slurm/scaling_campaign.sh                  # submit every run (sbatch)
#   DRY=1 scripts/slurm/scaling_campaign.sh            # only print what would be submitted
#   RANKS="16 32 64 128 256" STRONG_FIBERS=4000 FIBERS_PER_RANK=50 \
#       scripts/slurm/scaling_campaign.sh
#   PETSC="-u_pc_type gamg" TAG=_gamg scripts/slurm/scaling_campaign.sh   # another u-solver
#   LOCAL=1 RANKS="1 2" STRONG_FIBERS=20 FIBERS_PER_RANK=10 scripts/slurm/scaling_campaign.sh
#                                                      # a workstation: mpirun, one at a time
#   .venv/bin/python scripts/bench/campaign_table.py results/scaling   # the tables afterwards
#
# Strong scaling: one packing of STRONG_FIBERS fibers (the rve-500 scene's Vf, radius and
# mesh sizes) on every rank count of RANKS. Weak scaling: FIBERS_PER_RANK x R fibers on R
# ranks, so the cells per rank stay about equal. Each run is STEPS elastic load steps
# (fields, plots and checkpoints off): it measures one staggered iteration (u Newton
# solve, damage solve, interface update), the set-up (mesh generation, distribution) and
# the peak memory, not the fracture process. Runs go to OUT/strong-np<R><TAG> and
# OUT/weak-np<R><TAG>; an existing run folder is left alone unless FORCE=1.
set -euo pipefail
cd "$(dirname "$0")/../.."
RANKS=${RANKS:-"1 2 4 8 16 32 64"}
STRONG_FIBERS=${STRONG_FIBERS:-500}
FIBERS_PER_RANK=${FIBERS_PER_RANK:-50}
OUT=${OUT:-results/scaling}
TAG=${TAG:-}
TIME=${TIME:-01:00:00}
export STEPS=${STEPS:-4} STEP=${STEP:-0.001} SETS=${SETS:-} PETSC=${PETSC:-}

for r in $RANKS; do
    [[ "$r" =~ ^[1-9][0-9]*$ ]] || {
        echo "RANKS = '$RANKS': '$r' is not a positive integer (allowed: a list of them)" >&2
        exit 2; }
done
for key in STRONG_FIBERS FIBERS_PER_RANK STEPS; do
    [[ "${!key}" =~ ^[1-9][0-9]*$ ]] || {
        echo "$key = '${!key}': allowed a positive integer" >&2; exit 2; }
done
mkdir -p "$OUT"

submit() {  # mode ranks fibers
    local run="$OUT/$1-np$2$TAG"
    if [ -e "$run/summary.json" ] && [ "${FORCE:-0}" != 1 ]; then
        echo "$run: done already (FORCE=1 to repeat)"; return
    fi
    if [ "${LOCAL:-0}" = 1 ]; then
        echo "$run: $3 fibers on $2 ranks (mpirun)"
        [ "${DRY:-0}" = 1 ] && return
        FIBERS=$3 OUT=$run LAUNCH="mpirun -n $2" bash scripts/slurm/scaling_job.sbatch \
            > "$run.out" 2>&1 || echo "$run: failed, see $run.out"
    else
        local cmd=(sbatch --ntasks="$2" --time="$TIME" --job-name="pf-$1-$2"
                   --output="$run.out" --export="ALL,FIBERS=$3,OUT=$run"
                   scripts/slurm/scaling_job.sbatch)
        echo "${cmd[*]}"
        [ "${DRY:-0}" = 1 ] || "${cmd[@]}"
    fi
}

for r in $RANKS; do
    submit strong "$r" "$STRONG_FIBERS"
    submit weak "$r" $((FIBERS_PER_RANK * r))
done
