"""SIGTERM for the command line, safe from the libraries that trap it.

METIS — the nested-dissection ordering that CHOLMOD (and MUMPS) call for every factorization —
installs its own SIGTERM handler for the length of each ``METIS_NodeND`` and longjmps out of it
on a signal; CHOLMOD then falls back to AMD and the run goes on. A SIGTERM sent 0.2–0.3 s after
the modes of ``voxmodal compare --sizes 2 --lod 2`` landed there, was swallowed, and the run
ended 80–150 s later with status 0 (measured with strace: ``gk_sigtrap`` → ``__sysv_signal``).
A handler cannot win that race, and blocking the signal in the main thread alone hands it to a
BLAS worker thread, which would run METIS's handler there. So the console command blocks SIGTERM
in every thread — it starts itself again with the signal blocked, before numpy starts its thread
pools (they inherit the mask) — and one thread takes it with ``sigwait`` and raises it in the
main thread, where :func:`voxmodal.render.app.cli.main` turns it into one line and status 143
(at the main thread's next Python instruction, as for any handler: a sleep is not cut short).
"""

from __future__ import annotations

import os
import signal
import sys
import threading

# blocked in the started-again process; its children inherit the mask (the command starts none)
HELD = {signal.SIGTERM}


def sigterm_blocked() -> bool:
    """True when SIGTERM is blocked in the calling thread (never where signals have no masks)."""
    if not hasattr(signal, "pthread_sigmask"):      # Windows: Python's handler as before
        return False
    return signal.SIGTERM in signal.pthread_sigmask(signal.SIG_BLOCK, set())


def restart_with_sigterm_blocked() -> None:
    """Start this command again (same pid, same arguments) with SIGTERM blocked, unless it is
    already blocked or PETSc is already loaded (MPI must start in the new image only). Returns
    only when it does nothing."""
    if (not hasattr(signal, "pthread_sigmask") or sigterm_blocked()
            or "petsc4py.PETSc" in sys.modules or not sys.orig_argv or not sys.executable):
        return
    sys.stdout.flush()
    sys.stderr.flush()
    signal.pthread_sigmask(signal.SIG_BLOCK, HELD)   # a SIGTERM from now on waits in the kernel
    try:
        os.execv(sys.executable, sys.orig_argv)
    except OSError:   # not startable again: go on as before (the race above stays)
        signal.pthread_sigmask(signal.SIG_UNBLOCK, HELD)


def forward_sigterm() -> threading.Thread | None:
    """When SIGTERM is blocked here, a daemon thread that waits for it and raises it in the main
    thread (``_thread.interrupt_main``), so that the Python handler there runs; a second SIGTERM
    ends the process at once (status 143). Returns the thread, or None when not blocked."""
    if not sigterm_blocked():
        return None

    def wait() -> None:
        import _thread

        signal.sigwait(HELD)
        _thread.interrupt_main(signal.SIGTERM)
        signal.sigwait(HELD)
        os._exit(128 + signal.SIGTERM)

    thread = threading.Thread(target=wait, name="voxmodal-sigterm", daemon=True)
    thread.start()
    return thread
