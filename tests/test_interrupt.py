"""The compiled path runs in bounded chunks: Ctrl-C and a sweep's timeout get through, and the
results do not change (issue 19)."""

import _thread
import threading
import time

import numpy as np
import pytest
from numpy.testing import assert_allclose

from cablestation import coords, propagator, responses
from cablestation import equilibrium as eqm
from cablestation.nonlinear import Model


def compiled_propagator(case, e, q0, qdot0):
    model = Model(case)
    y0 = coords.state_from_q(e, case.Omega, q0, qdot0)
    try:
        prop = propagator.Propagator(model, 0.0, y0, 1e-10, propagator.tolerance_scale(case, e, y0), compiled=True)
    except ImportError:
        pytest.skip("numba is not installed: no compiled path")
    return prop


@pytest.fixture(scope="module")
def start(fig3):
    e = eqm.solve(fig3)
    q0, qdot0 = responses.initial_q(e, fig3.scenario("case1"))
    return fig3, e, q0, qdot0


def test_chunks_give_the_same_states_to_the_bit(start, monkeypatch):
    t = np.linspace(0.0, 3000.0, 7)            # outputs far apart: chunks end at times not asked for
    whole = compiled_propagator(*start)
    monkeypatch.setattr(propagator, "CHUNK_SECONDS", 1e9)
    Y1 = whole.run(t)
    monkeypatch.setattr(propagator, "CHUNK_SECONDS", 1e-5)
    chunked = compiled_propagator(*start)
    calls = []
    run = chunked._run

    def counting(*args):
        calls.append(args[0][-1])
        return run(*args)

    chunked._run = counting
    Y2 = chunked.run(t)
    assert len(calls) > 50                       # it did run in many pieces
    assert np.array_equal(Y1, Y2) and whole.nfev == chunked.nfev and whole.events == chunked.events


@pytest.fixture
def python_sigint_handler():
    """Python's own SIGINT handler, as a command has it, for the test's duration (interrupt_main
    does nothing where SIGINT is ignored or at the system's default)."""
    import signal
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, previous)


def test_a_keyboard_interrupt_stops_a_long_compiled_run(start, python_sigint_handler):
    prop = compiled_propagator(*start)
    prop.run(np.array([0.0, 1.0]))               # the compiled module is loaded, not timed here
    timer = threading.Timer(0.3, _thread.interrupt_main)     # SIGINT's handler, as Ctrl-C calls it
    t0 = time.perf_counter()
    timer.start()
    with pytest.raises(KeyboardInterrupt):
        prop.run(np.array([1.0, 3e6]))           # some 200 s of compiled work in one request
    waited = time.perf_counter() - t0 - 0.3
    assert waited < 0.5, f"the interrupt waited {waited:.2f} s"
    # The current point is untouched, and the run goes on from there (a restart: the step size
    # it keeps differs from an uninterrupted run's, so agreement is to the tolerance, 1e-10).
    assert prop.t == 1.0
    fresh = compiled_propagator(*start)
    fresh.run(np.array([0.0, 1.0]))
    assert_allclose(prop.run(np.array([1.0, 50.0])), fresh.run(np.array([1.0, 50.0])), rtol=1e-8, atol=1e-10)


class PointTimeout(Exception):
    pass


def test_an_exception_raised_in_the_running_thread_stops_a_compiled_run(start):
    # What a sweep's --timeout does: PyThreadState_SetAsyncExc on the worker thread, which
    # takes effect when the thread next runs Python, i.e. between two chunks.
    import ctypes
    prop = compiled_propagator(*start)
    prop.run(np.array([0.0, 1.0]))
    result = {}

    def work():
        t0 = time.perf_counter()
        try:
            prop.run(np.array([1.0, 3e6]))
            result["outcome"] = "finished"
        except PointTimeout:
            result["outcome"] = "timed out"
        result["seconds"] = time.perf_counter() - t0

    worker = threading.Thread(target=work)
    worker.start()
    time.sleep(0.3)
    ctypes.pythonapi.PyThreadState_SetAsyncExc(ctypes.c_ulong(worker.ident), ctypes.py_object(PointTimeout))
    worker.join(10.0)
    assert not worker.is_alive() and result["outcome"] == "timed out"
    assert result["seconds"] < 0.3 + 0.5
