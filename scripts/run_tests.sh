#!/usr/bin/env bash
# The whole suite: serially, then the tests marked `mpi` on 2 ranks and on 4 ranks
# (rank 0 prints).
set -uo pipefail
cd "$(dirname "$0")/.."
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1 OMPI_MCA_rmaps_base_oversubscribe=1
export OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1
PY=.venv/bin/python
echo "=== serial tests ==="
$PY -m pytest -q --color=no "$@"
rc1=$?
echo "=== MPI tests on 2 ranks ==="
timeout 1200 mpirun -n 2 bash -c '
  if [ "${OMPI_COMM_WORLD_RANK:-0}" = 0 ]; then exec '"$PY"' -m pytest -q --color=no -m mpi '"$*"';
  else exec '"$PY"' -m pytest -q --color=no -m mpi '"$*"' >/tmp/pfpetsc-pytest-rank1.log 2>&1; fi'
rc2=$?
if [ $rc2 -ne 0 ] && [ -f /tmp/pfpetsc-pytest-rank1.log ]; then
  echo "--- rank 1 output (tail) ---"; tail -n 40 /tmp/pfpetsc-pytest-rank1.log
fi
# the same tests on 4 ranks (oversubscribed on a 2-core machine: this checks partitions
# other than two, not speed)
echo "=== MPI tests on 4 ranks (oversubscribed) ==="
timeout 1200 mpirun -n 4 bash -c '
  if [ "${OMPI_COMM_WORLD_RANK:-0}" = 0 ]; then exec '"$PY"' -m pytest -q --color=no -m mpi '"$*"';
  else exec '"$PY"' -m pytest -q --color=no -m mpi '"$*"' >/tmp/pfpetsc-pytest-rank$OMPI_COMM_WORLD_RANK-of-4.log 2>&1; fi'
rc4=$?
if [ $rc4 -ne 0 ]; then
  for r in 1 2 3; do
    [ -f /tmp/pfpetsc-pytest-rank$r-of-4.log ] && { echo "--- rank $r of 4 (tail) ---"; tail -n 20 /tmp/pfpetsc-pytest-rank$r-of-4.log; }
  done
fi
echo "serial: exit $rc1, 2 ranks: exit $rc2, 4 ranks: exit $rc4"
[ $rc1 -eq 0 ] && [ $rc2 -eq 0 ] && [ $rc4 -eq 0 ]
