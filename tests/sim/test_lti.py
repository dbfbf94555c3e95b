"""The batched mixed-hold simulator against closed forms and between its two methods."""

import control as ct
import numpy as np
import pytest

from robustfdi.errors import InputError, SimulationError
from robustfdi.sim.lti import BlockRecursion, simulate_batch


def test_zoh_step_and_foh_ramp_match_closed_forms():
    # y' = -2 y + 2 u: ZOH step -> 1 - e^{-2t}; FOH ramp u = t -> t - 1/2 + e^{-2t}/2
    sys = ct.ss([[-2.0]], [[2.0, 2.0]], [[1.0]], [[0.0, 0.0]])
    dt = 0.1
    t = np.arange(0, 3, dt)
    u = np.vstack([np.ones_like(t), np.zeros_like(t)])
    np.testing.assert_allclose(simulate_batch(sys, dt, u, foh_inputs=(1,))[0], 1 - np.exp(-2 * t), atol=1e-13)
    u = np.vstack([np.zeros_like(t), t])
    np.testing.assert_allclose(simulate_batch(sys, dt, u, foh_inputs=(1,))[0],
                               t - 0.5 + 0.5 * np.exp(-2 * t), atol=1e-13)


def test_foh_with_nonzero_first_sample_and_feedthrough():
    # u = 1 + t held first-order, y = x + 0.5 u with x' = -x + u: x = t + e^{-t} - 1 + (1 - e^{-t})
    sys = ct.ss([[-1.0]], [[1.0]], [[1.0]], [[0.5]])
    dt = 0.05
    t = np.arange(0, 2, dt)
    y = simulate_batch(sys, dt, (1 + t)[None], foh_inputs=(0,))[0]
    np.testing.assert_allclose(y, t + 0.5 * (1 + t), atol=1e-13)


def _stable_random_system(seed, n, ny, nu):
    """Random (A, B, C, D) with A shifted so that its eigenvalues have real parts <= -0.2."""
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((n, n)) * 3.0
    A -= (np.max(np.linalg.eigvals(A).real) + 0.2) * np.eye(n)
    return ct.ss(A, rng.standard_normal((n, nu)), rng.standard_normal((ny, n)), rng.standard_normal((ny, nu)))


@pytest.mark.parametrize("foh", [(), (0, 2)])
def test_block_step_and_fft_methods_agree_on_random_systems(foh):
    rng = np.random.default_rng(3)
    sys = _stable_random_system(3, 12, 2, 3)
    u = rng.standard_normal((7, 3, 601))                 # 601 samples: not a multiple of the blocks below
    x0 = rng.standard_normal(12)
    a = simulate_batch(sys, 0.01, u, foh_inputs=foh, method="step", x0=x0)
    scale = np.abs(a).max()
    assert np.abs(simulate_batch(sys, 0.01, u, foh_inputs=foh, method="fft", x0=x0) - a).max() <= 1e-11 * scale
    for block_steps in (1, 5, 16, 700):                  # 700 > nt: one short block
        b = simulate_batch(sys, 0.01, u, foh_inputs=foh, method="block", x0=x0, block_steps=block_steps)
        assert np.abs(b - a).max() <= 1e-12 * scale, block_steps
    # batched equals one run at a time; chunks of runs do not change the result
    np.testing.assert_allclose(simulate_batch(sys, 0.01, u[3], foh_inputs=foh, x0=x0), a[3], atol=1e-12 * scale)
    np.testing.assert_allclose(simulate_batch(sys, 0.01, u, foh_inputs=foh, x0=x0, chunk_runs=2), a,
                               atol=1e-12 * scale)
    np.testing.assert_allclose(simulate_batch(sys, 0.01, u, foh_inputs=foh, outputs=[1], method="fft")[:, 0],
                               simulate_batch(sys, 0.01, u, foh_inputs=foh, method="step")[:, 1], atol=1e-11)


def test_input_subsets_scales_and_offsets_equal_the_full_simulation():
    rng = np.random.default_rng(8)
    sys = _stable_random_system(8, 9, 3, 4)
    u = rng.standard_normal((5, 4, 333))
    full = simulate_batch(sys, 0.02, u, foh_inputs=(1, 3), outputs=[2, 0], method="step")
    scale = np.abs(full).max()
    # inputs 1 and 3 as unit samples scaled inside the matrices, plus a common response to inputs 0 and 2
    recursion = BlockRecursion(sys, 0.02, inputs=[3, 1], outputs=[2, 0], foh_inputs=(1, 3), input_scale=[2.0, 0.5])
    common = simulate_batch(sys, 0.02, u[:1, [0, 2]], inputs=[0, 2], foh_inputs=(1, 3), outputs=[2, 0])
    y = np.empty_like(full)
    recursion.run(u[:, [3, 1]] / [[2.0], [0.5]], out=y, offset=common)    # inputs 0 and 2 of run 0 in every run
    expected = simulate_batch(sys, 0.02, np.concatenate([np.broadcast_to(u[:1, [0, 2]], (5, 2, 333)), u[:, [1, 3]]],
                                                        axis=1), inputs=[0, 2, 1, 3], foh_inputs=(1, 3),
                              outputs=[2, 0], method="step")
    assert np.abs(y - expected).max() <= 1e-12 * scale
    assert np.abs(simulate_batch(sys, 0.02, u[:, [0, 2, 3, 1]], inputs=[0, 2, 3, 1], foh_inputs=(1, 3),
                                 outputs=[2, 0]) - full).max() <= 1e-12 * scale
    x0 = rng.standard_normal((5, 9))
    with_state = simulate_batch(sys, 0.02, u, foh_inputs=(1, 3), x0=x0, method="step")
    np.testing.assert_allclose(BlockRecursion(sys, 0.02, foh_inputs=(1, 3)).run(u, x0=x0), with_state,
                               atol=1e-12 * np.abs(with_state).max())


def test_static_system_is_its_feedthrough():
    sys = ct.ss([], [], [], [[2.0, 1.0]])
    u = np.random.default_rng(0).standard_normal((3, 2, 50))
    for method in ("block", "step", "fft"):
        np.testing.assert_allclose(simulate_batch(sys, 0.1, u, method=method, foh_inputs=(1,))[:, 0],
                                   2 * u[:, 0] + u[:, 1], rtol=1e-14, atol=1e-14)


def test_bad_input_is_named():
    sys = ct.ss([[-1.0]], [[1.0]], [[1.0]], [[0.0]])
    with pytest.raises(InputError, match="shape"):
        simulate_batch(sys, 0.1, np.ones((2, 2, 5)))
    with pytest.raises(InputError, match="dt"):
        simulate_batch(sys, 0.0, np.ones((1, 5)))
    with pytest.raises(InputError, match="non-finite"):
        simulate_batch(sys, 0.1, np.full((1, 5), np.nan))
    with pytest.raises(InputError, match="continuous"):
        simulate_batch(ct.ss([[0.5]], [[1.0]], [[1.0]], [[0.0]], 0.1), 0.1, np.ones((1, 5)))
    unstable = ct.ss([[50.0]], [[1.0]], [[1.0]], [[0.0]])
    with pytest.raises(SimulationError, match="diverged"):
        simulate_batch(unstable, 1.0, np.ones((1, 400)))
    with pytest.raises(InputError, match=r"inputs must index the system's 1 inputs, got \[1\]"):
        simulate_batch(sys, 0.1, np.ones((1, 5)), inputs=[1])
    with pytest.raises(InputError, match=r"foh_inputs must index.*\[3\]"):
        simulate_batch(sys, 0.1, np.ones((1, 5)), foh_inputs=[3], method="step")
    with pytest.raises(InputError, match=r"outputs must index the system's 1 outputs"):
        simulate_batch(sys, 0.1, np.ones((1, 5)), outputs=[-1])
    with pytest.raises(InputError, match="input_scale"):
        BlockRecursion(sys, 0.1, input_scale=[1.0, 2.0])
    with pytest.raises(InputError, match="block_steps"):
        BlockRecursion(sys, 0.1, block_steps=0)
    with pytest.raises(InputError, match="offset of shape"):
        BlockRecursion(sys, 0.1).run(np.ones((2, 1, 5)), offset=np.zeros((3, 1, 5)))
    with pytest.raises(InputError, match="out must be"):
        BlockRecursion(sys, 0.1).run(np.ones((2, 1, 5)), out=np.zeros((2, 1, 4)))
    with pytest.raises(InputError, match="non-finite"):
        BlockRecursion(sys, 0.1).run(np.full((1, 1, 5), np.inf))
    with pytest.raises(SimulationError, match="diverged"):
        BlockRecursion(unstable, 1.0).run(np.ones((1, 1, 400)))
