"""The solves release the GIL: a Python thread keeps running while calibrate works."""

import threading
import time

import gcpose
from conftest import DEMO, DEMO_SIZE


def test_a_python_thread_runs_during_calibrate():
    kp = gcpose.read_openpose(DEMO, "body25b", people="all")
    count = [0]
    stop = threading.Event()

    def spin():
        while not stop.is_set():
            count[0] += 1

    t = threading.Thread(target=spin)
    t.start()
    try:
        # The thread's own pace, while this one sleeps (and so holds no GIL).
        c0, t0 = count[0], time.perf_counter()
        time.sleep(0.2)
        rate = (count[0] - c0) / (time.perf_counter() - t0)
        before, t0 = count[0], time.perf_counter()
        gcpose.calibrate(kp, "body25b", DEMO_SIZE)
        during, elapsed = count[0] - before, time.perf_counter() - t0
    finally:
        stop.set()
        t.join()
    # Held for the whole solve, the GIL would let the thread run only in the switch intervals
    # (5 ms) around the native call; released, it runs for much of the solve's seconds (sharing
    # the cores with the solver's own threads).
    assert elapsed > 0.5
    assert during > rate * 0.1 * elapsed, (during, rate, elapsed)
