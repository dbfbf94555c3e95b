"""sim.interconnection.connect against python-control's interconnect (numerical
linearization of the interconnected system, a different algorithm) and closed forms."""

import control as ct
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from robustfdi.errors import InputError
from robustfdi.sim.interconnection import connect


def _random_block(rng, n, inputs, outputs, name, direct=True):
    A = rng.standard_normal((n, n)) - 2.0 * n * np.eye(n)
    B, C = rng.standard_normal((n, len(inputs))), rng.standard_normal((len(outputs), n))
    D = rng.standard_normal((len(outputs), len(inputs))) * (0.3 if direct else 0.0)
    return ct.ss(A, B, C, D, inputs=inputs, outputs=outputs, name=name)


def _matrices_close(a, b, rtol):
    for x, y in zip((a.A, a.B, a.C, a.D), (b.A, b.B, b.C, b.D)):
        scale = max(np.max(np.abs(x), initial=0.0), 1.0)
        assert np.max(np.abs(x - y), initial=0.0) <= rtol * scale


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n_plant=st.integers(1, 5), n_controller=st.integers(0, 4))
def test_feedback_loop_matches_interconnect(seed, n_plant, n_controller):
    """A strictly proper plant under a controller with feedthrough, a reference summed in,
    a sensor-noise input and a disturbance summed into the plant input (python-control
    refuses algebraic loops, so the plant has none); its finite differences agree."""
    rng = np.random.default_rng(seed)
    G = _random_block(rng, n_plant, ["u_total"], ["y", "z"], "G", direct=False)
    K = (_random_block(rng, n_controller, ["e"], ["u"], "K") if n_controller
         else ct.ss([], [], [], [[0.4 * rng.standard_normal()]], inputs=["e"], outputs=["u"], name="K"))
    blocks = [G, K,
              ct.summing_junction(["r", "-y", "-noise"], "e", name="error"),
              ct.summing_junction(["u", "d"], "u_total", name="plant_input")]
    inputs, outputs = ["r", "noise", "d"], ["y", "z", "u", "e"]
    ours = connect(blocks, inputs, outputs, name="loop")
    reference = ct.interconnect(blocks, inplist=inputs, outlist=outputs, inputs=inputs, outputs=outputs,
                                check_unused=False)
    _matrices_close(ours, reference, 1e-9)
    assert list(ours.state_labels) == list(reference.state_labels)
    assert (list(ours.input_labels), list(ours.output_labels)) == (inputs, outputs)


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n_plant=st.integers(1, 5), n_controller=st.integers(1, 4))
def test_algebraic_loop_matches_feedback_formula(seed, n_plant, n_controller):
    """Both blocks with feedthrough (an algebraic loop through D_G and D_K): the same system
    as python-control's ``feedback``, which closes the loop by its (I + D_G D_K)^-1 formula."""
    rng = np.random.default_rng(seed)
    G = _random_block(rng, n_plant, ["u_total"], ["y"], "G")
    K = _random_block(rng, n_controller, ["y"], ["fb"], "K")
    ours = connect([G, K, ct.summing_junction(["r", "-fb"], "u_total", name="sum")], ["r"], ["y"])
    _matrices_close(ours, ct.feedback(G, K), 1e-12)


def test_unity_feedback_of_first_order_plant_in_closed_form():
    """G = b/(s + a) under u = k (r - y): x' = -(a + k b) x + k b r, y = x."""
    a, b, k = 1.5, 2.0, 3.0
    G = ct.ss([[-a]], [[b]], [[1.0]], [[0.0]], inputs=["u"], outputs=["y"], name="G")
    K = ct.ss([], [], [], [[k]], inputs=["e"], outputs=["u"], name="K")
    loop = connect([G, K, ct.summing_junction(["r", "-y"], "e", name="sum")], ["r"], ["y", "u"])
    np.testing.assert_array_equal(loop.A, [[-(a + k * b)]])
    np.testing.assert_array_equal(loop.B, [[k * b]])
    np.testing.assert_array_equal(loop.C, [[1.0], [-k]])
    np.testing.assert_array_equal(loop.D, [[0.0], [k]])


def test_static_loop_solved_exactly():
    """y = 0.5 (r + y) has y = r: the loop through two direct terms only, no states."""
    gain = ct.ss([], [], [], [[0.5]], inputs=["e"], outputs=["y"], name="half")
    loop = connect([gain, ct.summing_junction(["r", "y"], "e", name="sum")], ["r"], ["y"])
    assert loop.nstates == 0
    np.testing.assert_allclose(loop.D, [[1.0]], rtol=1e-15)


def test_unnamed_input_stays_zero_and_external_input_fans_out():
    G1 = ct.ss([[-1.0]], [[1.0, 1.0]], [[1.0]], [[0.0, 0.0]], inputs=["w", "unused"], outputs=["y1"], name="G1")
    G2 = ct.ss([[-2.0]], [[1.0]], [[1.0]], [[0.0]], inputs=["w"], outputs=["y2"], name="G2")
    loop = connect([G1, G2], ["w"], ["y1", "y2"])
    np.testing.assert_array_equal(loop.B, [[1.0], [1.0]])


@pytest.mark.parametrize("blocks, inputs, outputs, message", [
    (lambda: [ct.ss([], [], [], [[1.0]], inputs=["e"], outputs=["y"], name="one"),
              ct.summing_junction(["r", "y"], "e", name="sum")], ["r"], ["y"], "not well posed"),
    (lambda: [ct.ss([], [], [], [[1.0]], inputs=["a"], outputs=["y"], name="p"),
              ct.ss([], [], [], [[2.0]], inputs=["b"], outputs=["y"], name="q")], ["a", "b"], ["y"],
     "two blocks have an output named 'y'"),
    (lambda: [ct.ss([], [], [], [[1.0]], inputs=["a"], outputs=["y"], name="p")], ["a"], ["z"],
     "output 'z' is no block's output"),
    (lambda: [ct.ss([], [], [], [[1.0]], inputs=["a"], outputs=["y"], name="p")], ["a", "a"], ["y"],
     "inputs name 'a' more than once"),
    (lambda: [ct.tf([1.0], [1.0, 1.0])], ["u[0]"], ["y[0]"], "not a control.StateSpace"),
    (lambda: [ct.ss([[-1.0]], [[1.0]], [[1.0]], [[0.0]], 0.1, inputs=["a"], outputs=["y"], name="p"),
              ct.ss([[-1.0]], [[1.0]], [[1.0]], [[0.0]], inputs=["y"], outputs=["z"], name="q")], ["a"], ["z"],
     "different sampling times"),
])
def test_bad_interconnections_raise_input_error(blocks, inputs, outputs, message):
    with pytest.raises(InputError, match=message):
        connect(blocks(), inputs, outputs)
