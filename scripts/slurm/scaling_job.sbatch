#!/bin/bash
# One run of the scaling campaign (submitted by scripts/slurm/scaling_campaign.sh, which
# sets the variables below; not meant to be submitted by hand).
#   FIBERS   fibers of the packing (geometry.n_fibers of the rve-500 scene)
#   OUT      the run folder
#   STEPS, STEP   elastic load steps of STEP each (loading.max_strain = STEPS * STEP)
#   SETS     more --set overrides; PETSC: PETSc options (e.g. another u-solver); both
#            are split at spaces
#   (--exclusive below: timings want whole nodes, not nodes shared with other jobs)
#   LAUNCH   the MPI launcher (default srun; scaling_campaign.sh LOCAL=1 passes mpirun -n R)
#SBATCH --job-name=pf-scaling
#SBATCH --time=01:00:00
#SBATCH --exclusive
#SBATCH --output=%x-%j.log

set -euo pipefail
cd "${SLURM_SUBMIT_DIR:-$PWD}"
PFPETSC=${PFPETSC:-$PWD/.venv/bin/pfpetsc}
[ -x "$PFPETSC" ] || { echo "no $PFPETSC: run scripts/setup.sh first" >&2; exit 2; }
: "${FIBERS:?}" "${OUT:?}"
STEPS=${STEPS:-4}
STEP=${STEP:-0.001}
MAX=$(python3 -c "print(repr($STEPS * $STEP))")
export OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 SCOTCH_PTHREAD_NUMBER=1
set -f      # SETS, PETSC and LAUNCH are word lists: split them, but never glob
# shellcheck disable=SC2086
${LAUNCH:-srun} "$PFPETSC" run rve-500 --out "$OUT" --force -q \
    --set geometry.n_fibers="$FIBERS" \
    --set loading.max_strain="$MAX" --set loading.initial_step="$STEP" \
    --set loading.max_step="$STEP" \
    --set output.fields=false --set output.plots=false --set output.checkpoint_every=1000000 \
    ${SETS:-} ${PETSC:-} -log_view ":$OUT.log_view.txt"
