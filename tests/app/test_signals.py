"""The console command's SIGTERM: blocked in every thread, taken by one, raised in the main one."""

import subprocess
import sys
import textwrap

PROGRAM = textwrap.dedent("""
    import os, signal, sys, time
    from voxmodal.render.app import signals
    signals.restart_with_sigterm_blocked()        # starts this program again, SIGTERM blocked
    import numpy, scipy.sparse.linalg             # their BLAS thread pools start now
    from voxmodal.fem.petsc import petsc_modules
    petsc_modules()                               # and MPI's threads
    def blocked(tid):
        mask = [l for l in open(f"/proc/self/task/{tid}/status") if l.startswith("SigBlk")]
        return bool(int(mask[0].split()[1], 16) & (1 << (signal.SIGTERM - 1)))
    tasks = os.listdir("/proc/self/task")
    class Stop(BaseException):
        pass
    def stop(signum, frame):
        raise Stop
    signal.signal(signal.SIGTERM, stop)
    signals.forward_sigterm()
    try:
        os.kill(os.getpid(), signal.SIGTERM)
        for _ in range(100):   # short sleeps: a raised signal wakes no sleep, it comes between
            time.sleep(0.1)
        print("not raised")
    except Stop:
        print(len(tasks), sum(map(blocked, tasks)), "raised in the main thread")
""")


def test_sigterm_is_blocked_in_every_thread_and_still_reaches_the_main_one(tmp_path):
    script = tmp_path / "program.py"
    script.write_text(PROGRAM)
    out = subprocess.run([sys.executable, str(script)], capture_output=True, text=True,
                         timeout=60)
    assert out.returncode == 0, out.stderr
    threads, blocked, *rest = out.stdout.split()
    assert int(threads) > 1 and blocked == threads, out.stdout   # BLAS and MPI threads too
    assert " ".join(rest) == "raised in the main thread"


def test_a_caller_of_main_keeps_its_own_signal_mask():
    from voxmodal.render.app import signals

    assert not signals.sigterm_blocked()
    assert signals.forward_sigterm() is None      # nothing blocked: Python's handler answers
