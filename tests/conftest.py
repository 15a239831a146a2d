"""Under ``mpiexec``, a test that fails on one rank ends every rank at once.

Without this, the other ranks wait in the next collective call for the rank that left
it, and the launcher's timeout (``tests/_mpi.py``) ends the run ten minutes later with
the failure's report lost. The failing rank prints its report, then ``MPI_Abort``.
"""

import sys

import pytest


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    outcome = yield
    report = outcome.get_result()
    mpi = sys.modules.get("mpi4py.MPI")  # only where a test has started MPI
    if not report.failed or mpi is None or not mpi.Is_initialized() or mpi.Is_finalized():
        return
    world = mpi.COMM_WORLD
    if world.size > 1:
        print(f"\n[rank {world.rank}] {item.nodeid} FAILED:\n{report.longreprtext}", flush=True)
        sys.stderr.flush()
        world.Abort(1)
