"""pipelines.forked.ForkedCall: a function run in a forked process, its result or its failure taken back."""

import gc
import os
import time

import pytest

from pipelines.forked import ForkedCall, may_fork

pytestmark = pytest.mark.skipif(not hasattr(os, "fork"), reason="no fork here")


def _pid_and(x):
    return os.getpid(), x


def _boom():
    raise ValueError("no such logger")


def test_the_result_comes_from_another_process():
    call = ForkedCall.fork(_pid_and, {"ppm": [1.5, -2.0]})
    ok, (pid, value) = call.result()
    assert ok and pid != os.getpid() and pid == call.pid and value == {"ppm": [1.5, -2.0]}
    assert call.result() == (False, "already taken or cancelled")  # taken once


def test_a_failure_says_what_failed():
    ok, why = ForkedCall.fork(_boom).result()
    assert not ok and why == "ValueError: no such logger"
    ok, why = ForkedCall.fork(lambda: (lambda: 1)).result()  # a result that cannot be pickled
    assert not ok and "pickle" in why.lower()
    ok, why = ForkedCall.fork(os._exit, 3).result()  # a process that dies without a result
    assert not ok and "status" in why


def test_running_cancel_and_a_forgotten_call():
    call = ForkedCall.fork(time.sleep, 30)
    assert call.running
    call.cancel()
    assert not call.running and call.result()[0] is False
    with pytest.raises(ChildProcessError):  # reaped
        os.waitpid(call.pid, os.WNOHANG)
    quick = ForkedCall.fork(abs, -2)
    while quick.running:  # reaped by running(): result() still has the value
        time.sleep(0.01)
    assert quick.result() == (True, 2)
    forgotten = ForkedCall.fork(time.sleep, 30)
    pid = forgotten.pid
    del forgotten
    gc.collect()
    with pytest.raises(ChildProcessError):
        os.waitpid(pid, os.WNOHANG)


def test_no_fork_beside_other_threads():
    import threading

    stop = threading.Event()
    t = threading.Thread(target=stop.wait)
    t.start()
    try:
        assert not may_fork() and ForkedCall.start(abs, -1) is None
    finally:
        stop.set()
        t.join()


def _spin(seconds):
    end = time.process_time() + seconds
    while time.process_time() < end:
        pass


@pytest.mark.skipif(not os.path.exists("/proc/stat"), reason="no /proc/stat")
def test_the_load_of_others_is_what_other_processes_ran():
    """This process's own work does not count; another process's does (a busy process beside the test)."""
    import subprocess
    import sys

    from pipelines.forked import cpu_snapshot, load_of_others

    start = cpu_snapshot()
    assert load_of_others(start) is None  # too short an interval to say
    _spin(1.2)
    assert load_of_others(start) < 0.5
    busy = subprocess.Popen([sys.executable, "-c", "import time\nt = time.process_time() + 3\n"
                             "while time.process_time() < t: pass"])
    try:
        start = cpu_snapshot()
        time.sleep(1.5)
        assert load_of_others(start) > 0.5
    finally:
        busy.kill()
        busy.wait()
