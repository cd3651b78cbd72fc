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
# ranks, so the cells per rank stay about equal. Each run is STEPS (>= 2) elastic load
# steps of STEP (fields, plots and checkpoints off): it measures one staggered iteration
# (u Newton solve, damage solve, interface update) over the steps after the first, the
# set-up (mesh generation, distribution) and the peak memory, not the fracture process.
# Runs go to OUT/strong-np<R><TAG> and OUT/weak-np<R><TAG>. SETS (more --set words) and
# PETSC (PETSc options) are split at spaces: their values cannot contain one.
#
# A run whose summary.json says it completed is not repeated unless FORCE=1; any other
# folder of that name is run again (pfpetsc --force clears it). Submit a campaign once and
# collect it when its jobs ended: jobs still queued are not known to this script, and
# submitting again would start them twice. Use another TAG (or OUT) when STRONG_FIBERS,
# STEPS, SETS or PETSC change, so one table does not mix two problems.
set -uo pipefail
fail() { echo "scaling_campaign: $*" >&2; exit 2; }

RANKS=${RANKS:-"1 2 4 8 16 32 64"}
STRONG_FIBERS=${STRONG_FIBERS:-500}
FIBERS_PER_RANK=${FIBERS_PER_RANK:-50}
OUT=${OUT:-results/scaling}
TAG=${TAG:-}
TIME=${TIME:-01:00:00}
export STEPS=${STEPS:-4} STEP=${STEP:-0.001} SETS=${SETS:-} PETSC=${PETSC:-}

[ -n "${RANKS// /}" ] || fail "RANKS = '$RANKS': allowed a list of positive integers"
seen=" "
for r in $RANKS; do
    [[ "$r" =~ ^[1-9][0-9]*$ ]] ||
        fail "RANKS = '$RANKS': '$r' is not a positive integer (allowed: a list of them)"
    [[ "$seen" == *" $r "* ]] && fail "RANKS = '$RANKS': $r appears twice"
    seen="$seen$r "
done
for key in STRONG_FIBERS FIBERS_PER_RANK; do
    [[ "${!key}" =~ ^[1-9][0-9]*$ ]] || fail "$key = '${!key}': allowed a positive integer"
done
[[ "$STEPS" =~ ^[0-9]+$ ]] && [ "$STEPS" -ge 2 ] ||
    fail "STEPS = '$STEPS': allowed an integer >= 2 (the first step holds the set-up)"
[[ "$STEP" =~ ^([0-9]+\.?[0-9]*|\.[0-9]+)([eE][-+]?[0-9]+)?$ ]] &&
    python3 -c "import sys; sys.exit(not float('$STEP') > 0)" ||
    fail "STEP = '$STEP': allowed a number > 0"
[[ "$TAG" =~ ^[A-Za-z0-9_.-]*$ ]] || fail "TAG = '$TAG': allowed letters, digits, _ . -"
[[ "$OUT" == *,* ]] && fail "OUT = '$OUT': no commas allowed (sbatch --export splits at them)"
OUT=$(python3 -c 'import os, sys; print(os.path.abspath(sys.argv[1]))' "$OUT")
cd "$(dirname "$0")/../.." || exit 2
REPO=$PWD
[ "${DRY:-0}" = 1 ] || mkdir -p "$OUT" || fail "OUT = '$OUT': cannot create it"

completed() {  # run folder
    python3 - "$1/summary.json" <<'P' 2>/dev/null
import json, sys
try:
    sys.exit(0 if json.load(open(sys.argv[1])).get("completed") else 1)
except (OSError, ValueError):
    sys.exit(1)
P
}

failures=0
submit() {  # mode ranks fibers
    local run="$OUT/$1-np$2$TAG"
    if completed "$run" && [ "${FORCE:-0}" != 1 ]; then
        echo "$run: done already (FORCE=1 to repeat)"; return
    fi
    if [ "${LOCAL:-0}" = 1 ]; then
        echo "$run: $3 fibers on $2 ranks (mpirun)"
        [ "${DRY:-0}" = 1 ] && return
        if ! SLURM_SUBMIT_DIR=$REPO FIBERS=$3 OUT=$run LAUNCH="mpirun -n $2" \
                bash scripts/slurm/scaling_job.sbatch > "$run.out" 2>&1; then
            echo "$run: failed, see $run.out" >&2; failures=$((failures + 1))
        fi
    else
        local cmd=(sbatch --ntasks="$2" --time="$TIME" --job-name="pf-$1-$2$TAG"
                   --output="$run.out" --export="ALL,FIBERS=$3,OUT=$run"
                   scripts/slurm/scaling_job.sbatch)
        printf '%q ' "${cmd[@]}"; echo
        [ "${DRY:-0}" = 1 ] && return
        "${cmd[@]}" || { echo "$run: sbatch failed" >&2; failures=$((failures + 1)); }
    fi
}

for r in $RANKS; do
    submit strong "$r" "$STRONG_FIBERS"
    submit weak "$r" $((FIBERS_PER_RANK * r))
done
if [ "$failures" -gt 0 ]; then
    echo "scaling_campaign: $failures run(s) failed" >&2; exit 1
fi
