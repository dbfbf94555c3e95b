"""Exact batched simulation of continuous-time LTI systems on a uniform grid.

One simulator for every linear run of the package (single closed-loop scenarios,
thousands of Monte Carlo runs): inputs are sampled on the grid ``t_k = k dt`` and
each input channel is held either

* zero-order (ZOH): ``u(t) = u_k`` on ``[t_k, t_{k+1})`` (piecewise-constant
  commands and faults), or
* first-order (FOH): linear between ``u_k`` and ``u_{k+1}`` (band-limited noise,
  :class:`robustfdi.sim.scenarios.SensorNoise`).

Discretization (Franklin, Powell & Workman, *Digital Control of Dynamic Systems*,
3rd ed., sec. 6.3.1 / 6.3.3): with ``M = [[A, B_z, B_f, 0], [0, 0, 0, 0], [0, 0, 0, I],
[0, 0, 0, 0]] dt`` and ``E = expm(M)``, one step is
``x_{k+1} = Phi x_k + G0 u_k + G1 u_{k+1}`` where ZOH columns have ``G0 = E_z``,
``G1 = 0`` and FOH columns ``G0 = E_f - E_s / dt``, ``G1 = E_s / dt``.  The change
of variable ``z_k = x_k - G1 u_k`` gives the ordinary discrete system
``z_{k+1} = Phi z_k + (Phi G1 + G0) u_k``, ``y_k = C z_k + (D + C G1) u_k``,
``z_0 = x_0 - G1 u_0``, which the methods below propagate; the result is exact up
to rounding for inputs that follow the hold assumption.

Methods (same result to rounding, compared in ``tests/sim/test_lti.py``):

* ``"block"`` (the default for more than one block of samples): the lifted (block)
  form of the same recursion.  With ``L`` = ``block_steps`` samples per block, the
  state at the block's start ``z_{jL}`` and the block's inputs ``U_j = [u_{jL} ..
  u_{jL+L-1}]`` give the block's outputs and the next block's state in one matrix
  product per block for all runs::

      [Y_j, z_{(j+1)L}] = [z_{jL}, U_j] M,   M = [[O, Phi^L], [T, Q]]

  with ``O`` the rows ``C Phi^l`` (l < L), ``T`` the block lower-triangular Toeplitz
  matrix of the Markov parameters ``Dz, C Gamma, C Phi Gamma, ...`` and ``Q`` the
  columns ``Phi^(L-1-l) Gamma`` (the lifting of Khargonekar, Poolla & Tannenbaum 1985,
  *IEEE TAC* 30(11); Chen & Francis 1995, *Optimal Sampled-Data Control Systems*,
  ch. 8).  Runs are the rows, so a product is a matrix-matrix product (BLAS 3) of
  ``runs x (n + nu L)`` by ``(n + nu L) x (ny L + n)``: ``2 (ny nu L + (ny + nu) n +
  n^2 / L)`` flops per run and sample (1110 for the study's loop, n = 32, nu = 4,
  ny = 3, L = 24) instead of the ``2 (n^2 + nu n + ny n)`` (2496) of stepping, and a
  Python loop over ``nt / L`` blocks instead of ``nt`` samples
  (``benchmarks/bench_montecarlo.py``);
* ``"step"``: the state of all runs advanced together, one matrix product
  ``Phi @ Z`` per step (Z has one column per run);
* ``"fft"``: the discrete impulse response ``h_k`` (ny x nu, one stepping per
  input) convolved with every run's inputs by FFT (linear, zero-padded to at least
  ``2 nt - 1``: no wrap-around), plus the free response of ``z_0``.  Its cost does
  not grow with the number of states.
"""

from __future__ import annotations

import control as ct
import numpy as np
import scipy.fft
from scipy.linalg import expm

from robustfdi.errors import InputError, SimulationError

__all__ = ["BlockRecursion", "mixed_hold_discretization", "simulate_batch"]


_CACHE_SIZE = 16
#: Samples per block of the block method: 24 was the fastest of 8-48 on the study's 32- and 34-state
#: loops (4 noise inputs, 3 outputs; 10-25 % over 16 in interleaved timings, ``bench_montecarlo.py --sweep``):
#: longer blocks mean fewer, longer strided copies per run but more flops in the Toeplitz part.
BLOCK_STEPS = 24
_DISCRETIZATION_CACHE: dict = {}
_RESPONSE_CACHE: dict = {}


def _remember(cache: dict, key, value):
    """Keep ``value`` under ``key``, dropping the oldest entry beyond ``_CACHE_SIZE`` (Monte
    Carlo campaigns simulate one system many times)."""
    if len(cache) >= _CACHE_SIZE:
        cache.pop(next(iter(cache)))
    cache[key] = value
    return value


def mixed_hold_discretization(A, B, dt: float, foh_inputs=()):
    """``(Phi, Gamma, G1)`` of the exact mixed-hold step in ``z = x - G1 u`` form.

    ``z_{k+1} = Phi z_k + Gamma u_k``; the outputs use ``C z_k + (D + C G1) u_k``.
    ``foh_inputs`` are the column indices of B held first-order; the others ZOH.
    Memoized on the matrices' bytes, dt and the hold pattern.
    """
    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float)
    if B.ndim != 2:
        B = B.reshape(A.shape[0], -1)
    n, m = B.shape
    foh = np.zeros(m, dtype=bool)
    foh[list(foh_inputs)] = True
    key = (A.shape, B.shape, A.tobytes(), B.tobytes(), float(dt), foh.tobytes())
    if key in _DISCRETIZATION_CACHE:
        return _DISCRETIZATION_CACHE[key]
    zoh_idx, foh_idx = np.flatnonzero(~foh), np.flatnonzero(foh)
    mz, mf = zoh_idx.size, foh_idx.size
    size = n + mz + 2 * mf
    M = np.zeros((size, size))
    M[:n, :n] = A
    M[:n, n:n + mz] = B[:, zoh_idx]
    M[:n, n + mz:n + mz + mf] = B[:, foh_idx]
    M[n + mz:n + mz + mf, n + mz + mf:] = np.eye(mf)
    E = expm(M * dt)
    Phi = E[:n, :n]
    G0, G1 = np.zeros((n, m)), np.zeros((n, m))
    G0[:, zoh_idx] = E[:n, n:n + mz]
    slope = E[:n, n + mz + mf:] / dt
    G0[:, foh_idx] = E[:n, n + mz:n + mz + mf] - slope
    G1[:, foh_idx] = slope
    return _remember(_DISCRETIZATION_CACHE, key, (Phi, Phi @ G1 + G0, G1))


def _matrices(sys):
    if not isinstance(sys, ct.StateSpace) or sys.isdtime(strict=True):
        raise InputError(f"expected a continuous-time control.StateSpace, got {type(sys).__name__}"
                         + ("" if not isinstance(sys, ct.StateSpace) else f" with dt = {sys.dt}"))
    return (np.asarray(M, dtype=float) for M in (sys.A, sys.B, sys.C, sys.D))


def _indices(label, chosen, count, kind="inputs"):
    """``chosen`` (None: all) as an index array into the system's ``count`` ``kind``."""
    index = np.arange(count) if chosen is None else np.asarray(list(chosen), dtype=int).reshape(-1)
    if index.size and (index.min() < 0 or index.max() >= count):
        raise InputError(f"{label} must index the system's {count} {kind}, got {index.tolist()}")
    return index


def _check_finite(y, u, A):
    """Raise the error that explains a non-finite response: bad input or an unstable system."""
    if np.all(np.isfinite(y)):
        return
    if not np.all(np.isfinite(u)):
        raise InputError("u has non-finite samples")
    raise SimulationError(f"linear simulation diverged (largest pole real part "
                          f"{np.max(np.linalg.eigvals(A).real) if A.size else 0.0:+.4g})")


class BlockRecursion:
    """The block method (module docstring) of one system, set up once for many batches.

    ``inputs``, ``outputs``, ``foh_inputs`` as in :func:`simulate_batch`; ``input_scale``
    (one factor per entry of ``inputs``, default 1) multiplies the inputs inside the
    matrices (e.g. unit normal samples and the noise's standard deviations), so that
    :meth:`run` needs no extra pass over the samples; ``block_steps``: L.  The
    discretization and the lifted matrices are memoized across instances.
    """

    def __init__(self, sys: ct.StateSpace, dt: float, *, inputs=None, outputs=None, foh_inputs=(),
                 input_scale=None, block_steps: int = BLOCK_STEPS):
        A, B, C, D = _matrices(sys)
        if not (np.isfinite(dt) and dt > 0):
            raise InputError(f"dt must be positive and finite, got {dt}")
        if int(block_steps) < 1:
            raise InputError(f"block_steps must be >= 1, got {block_steps}")
        columns = _indices("inputs", inputs, B.shape[1])
        rows = _indices("outputs", outputs, C.shape[0], "outputs")
        _indices("foh_inputs", foh_inputs, B.shape[1])
        scale = np.ones(columns.size) if input_scale is None else np.asarray(input_scale, dtype=float).reshape(-1)
        if scale.shape != columns.shape or not np.all(np.isfinite(scale)):
            raise InputError(f"input_scale needs {columns.size} finite factors, got {input_scale}")
        Phi, Gamma, G1 = mixed_hold_discretization(A, B, dt, foh_inputs)
        C = C[rows]
        Gamma, G1 = Gamma[:, columns] * scale, G1[:, columns] * scale
        self.A = A
        self.n, self.ninputs, self.noutputs, self.block_steps = A.shape[0], columns.size, rows.size, int(block_steps)
        self.G1 = G1
        with np.errstate(over="ignore", invalid="ignore"):      # an unstable system is reported by run
            self.M = _lifted(Phi, Gamma, C, D[rows][:, columns] * scale + C @ G1, self.block_steps)

    def run(self, u, *, x0=None, out=None, offset=None) -> np.ndarray:
        """Outputs (runs, noutputs, nt) for inputs ``u`` (runs, ninputs, nt) from the state
        ``x0`` ((n,) or (runs, n), default 0), plus ``offset`` if given (an array that
        broadcasts to the outputs, e.g. the response to the inputs common to all runs),
        written into ``out`` if given.  The runs are simulated together: pass ``u`` in
        chunks of a few hundred runs for cache (the result does not depend on the chunking)."""
        u = np.asarray(u, dtype=float)
        if u.ndim != 3 or u.shape[1] != self.ninputs or u.shape[2] < 1:
            raise InputError(f"u must have shape (runs, {self.ninputs}, nt), got {np.shape(u)}")
        runs, nu, nt = u.shape
        shape = (runs, self.noutputs, nt)
        if out is None:
            out = np.empty(shape)
        elif out.shape != shape or out.dtype != float:
            raise InputError(f"out must be a float array of shape {shape}, got {out.shape} ({out.dtype})")
        if offset is not None:
            offset = np.asarray(offset, dtype=float)
            try:
                offset = np.broadcast_to(offset, shape)
            except ValueError:
                raise InputError(f"offset of shape {offset.shape} does not broadcast to the outputs {shape}") from None
        n, ny, L, M = self.n, self.noutputs, self.block_steps, self.M
        if x0 is not None:
            x0 = np.asarray(x0, dtype=float)
            if x0.shape not in ((n,), (runs, n)):
                raise InputError(f"x0 must have shape ({n},) or ({runs}, {n}), got {x0.shape}")
        state_and_inputs = np.empty((runs, n + nu * L))
        block_inputs = state_and_inputs[:, n:].reshape(runs, nu, L)
        product = np.empty((runs, ny * L + n))
        block_outputs = product[:, :ny * L].reshape(runs, ny, L)
        full = nt // L
        with np.errstate(over="ignore", invalid="ignore"):      # divergence and bad input are reported below
            state_and_inputs[:, :n] = -u[:, :, 0] @ self.G1.T                  # z_0 = x_0 - G1 u_0
            if x0 is not None:
                state_and_inputs[:, :n] += x0
            for j in range(full):
                samples = slice(j * L, (j + 1) * L)
                block_inputs[...] = u[:, :, samples]
                np.matmul(state_and_inputs, M, out=product)
                if offset is None:
                    out[:, :, samples] = block_outputs
                else:
                    np.add(block_outputs, offset[:, :, samples], out=out[:, :, samples])
                state_and_inputs[:, :n] = product[:, ny * L:]
            rest = nt - full * L
            if rest:      # a shorter last block: T is block lower triangular, its leading rows and columns serve
                block_inputs[:, :, :rest] = u[:, :, full * L:]
                used = np.concatenate([np.arange(n), n + (np.arange(nu)[:, None] * L + np.arange(rest)).ravel()])
                wanted = (np.arange(ny)[:, None] * L + np.arange(rest)).ravel()
                last = (state_and_inputs[:, used] @ M[np.ix_(used, wanted)]).reshape(runs, ny, rest)
                out[:, :, full * L:] = last if offset is None else last + offset[:, :, full * L:]
        _check_finite(out, u, self.A)
        return out


def simulate_batch(sys: ct.StateSpace, dt: float, u, *, foh_inputs=(), inputs=None, outputs=None, x0=None,
                   method: str = "auto", chunk_runs: int = 256, block_steps: int = BLOCK_STEPS, out=None) -> np.ndarray:
    """Outputs of ``sys`` for a batch of input histories, exact for the holds.

    ``u``: (runs, len(inputs), nt) samples ``u_k`` at ``t_k = k dt`` (a 2-D array is
    one run); ``inputs``: indices of the inputs of ``sys`` that ``u`` holds, in its
    order (default all; the others are zero); ``foh_inputs``: indices (into the inputs
    of ``sys``) of those held first-order (others ZOH); ``outputs``: indices of the
    outputs wanted (default all); ``x0``: initial state (n,) or (runs, n), default zero.
    Returns (runs, len(outputs), nt) (2-D for a 2-D ``u``), written into ``out`` if
    given (a float array of that shape).  ``method``: ``"block"``, ``"step"``,
    ``"fft"`` or ``"auto"`` (block when ``nt > block_steps``, else step); all agree to
    rounding.  ``chunk_runs`` runs are simulated at a time (memory of the FFT method,
    cache of the block method); ``block_steps`` is the block method's ``L``
    (:data:`BLOCK_STEPS`; the result does not depend on it beyond rounding).  Raises :class:`SimulationError` if the
    response is not finite (unstable system over a long horizon).
    """
    A, B, C, D = _matrices(sys)
    u = np.asarray(u, dtype=float)
    single = u.ndim == 2
    if single:
        u = u[None]
    columns = _indices("inputs", inputs, B.shape[1])
    rows = _indices("outputs", outputs, C.shape[0], "outputs")
    _indices("foh_inputs", foh_inputs, B.shape[1])
    if u.ndim != 3 or u.shape[1] != columns.size or u.shape[2] < 1:
        raise InputError(f"u must have shape (runs, {columns.size}, nt) or ({columns.size}, nt), "
                         f"got {np.shape(u)}")
    if method not in ("auto", "block", "step", "fft"):
        raise InputError(f"method must be 'auto', 'block', 'step' or 'fft', got {method!r}")
    if int(chunk_runs) < 1:
        raise InputError(f"chunk_runs must be >= 1, got {chunk_runs}")
    runs, nu, nt = u.shape
    if x0 is not None:
        x0 = np.asarray(x0, dtype=float)
        if x0.shape not in ((A.shape[0],), (runs, A.shape[0])):
            raise InputError(f"x0 must have shape ({A.shape[0]},) or ({runs}, {A.shape[0]}), got {x0.shape}")
    shape = (runs, rows.size, nt)
    y = np.empty(shape) if out is None else (out[None] if single else out)
    if y.shape != shape or y.dtype != float:
        raise InputError(f"out must be a float array of shape {shape[1:] if single else shape}, got {np.shape(out)}")
    if method == "auto":
        method = "block" if nt > block_steps else "step"
    step = int(chunk_runs)
    if method == "block":
        recursion = BlockRecursion(sys, dt, inputs=columns, outputs=rows, foh_inputs=foh_inputs,
                                   block_steps=block_steps)
        for start in range(0, runs, step):
            part = slice(start, min(start + step, runs))
            recursion.run(u[part], x0=x0 if x0 is None or x0.ndim == 1 else x0[part], out=y[part])
        return y[0] if single else y
    if not (np.isfinite(dt) and dt > 0):
        raise InputError(f"dt must be positive and finite, got {dt}")
    Phi, Gamma, G1 = mixed_hold_discretization(A, B, dt, foh_inputs)
    C, Gamma, G1 = C[rows], Gamma[:, columns], G1[:, columns]
    Dz = D[rows][:, columns] + C @ G1
    with np.errstate(over="ignore", invalid="ignore"):      # divergence is reported below
        for start in range(0, runs, step):
            part = slice(start, min(start + step, runs))
            z0 = -u[part, :, 0] @ G1.T
            if x0 is not None:
                z0 += x0 if x0.ndim == 1 else x0[part]
            y[part] = (_fft if method == "fft" else _step)(Phi, Gamma, C, Dz, u[part], z0)
    _check_finite(y, u, A)
    return y[0] if single else y


def _lifted(Phi, Gamma, C, Dz, L):
    """``M`` of the block method (module docstring) for blocks of ``L`` samples.

    Rows: ``z`` (n), then input j at block sample l (row ``n + j L + l``); columns:
    output i at block sample l (column ``i L + l``), then the next block's ``z`` (n).
    Memoized on the matrices' bytes and L.
    """
    key = ("lifted", L, *(M.shape for M in (Phi, Gamma, C, Dz)), *(M.tobytes() for M in (Phi, Gamma, C, Dz)))
    if key in _RESPONSE_CACHE:
        return _RESPONSE_CACHE[key]
    n, nu, ny = Phi.shape[0], Gamma.shape[1], C.shape[0]
    powers = np.empty((L + 1, n, n))
    powers[0] = np.eye(n)
    for k in range(L):
        powers[k + 1] = Phi @ powers[k]
    observed = C @ powers[:L]                                  # (L, ny, n): C Phi^l
    markov = np.concatenate([Dz[None], observed[:L - 1] @ Gamma])     # (L, ny, nu): Dz, C Gamma, ...
    M = np.zeros((n + nu * L, ny * L + n))
    M[:n, :ny * L] = observed.transpose(2, 1, 0).reshape(n, ny * L)
    M[:n, ny * L:] = powers[L].T
    lag = np.arange(L)[None, :] - np.arange(L)[:, None]      # [l_in, l_out] = l_out - l_in
    toeplitz = np.where((lag >= 0)[:, :, None, None], markov[np.maximum(lag, 0)], 0.0)   # (l_in, l_out, ny, nu)
    M[n:, :ny * L] = toeplitz.transpose(3, 0, 2, 1).reshape(nu * L, ny * L)
    M[n:, ny * L:] = (powers[L - 1::-1] @ Gamma).transpose(2, 0, 1).reshape(nu * L, n)
    return _remember(_RESPONSE_CACHE, key, M)


def _step(Phi, Gamma, C, Dz, u, z0):
    runs, nu, nt = u.shape
    forcing = np.einsum("ij,rjk->kir", Gamma, u)     # (nt, n, runs)
    Z = np.empty((nt, Phi.shape[0], runs))
    Z[0] = z0.T
    for k in range(nt - 1):
        Z[k + 1] = Phi @ Z[k] + forcing[k]
    return np.einsum("ij,kjr->rik", C, Z) + np.einsum("ij,rjk->rik", Dz, u)


def _impulse_responses(Phi, Gamma, C, nt):
    """``h[k] = C Phi^(k-1) Gamma`` (k >= 1, ``h[0] = 0``) and the free responses ``C Phi^k``.

    Memoized on the matrices' bytes and nt.
    """
    key = (nt, *(M.shape for M in (Phi, Gamma, C)), *(M.tobytes() for M in (Phi, Gamma, C)))
    if key in _RESPONSE_CACHE:
        return _RESPONSE_CACHE[key]
    n, ny = Phi.shape[0], C.shape[0]
    # C Phi^k for k < block by stepping, then whole blocks at once: [C Phi^(jB+i)] = [C Phi^((j-1)B+i)] Phi^B
    block = min(nt, 64)
    observed = np.empty((nt, ny, n))
    observed[0] = C
    for k in range(1, block):
        observed[k] = observed[k - 1] @ Phi
    power = np.linalg.matrix_power(Phi, block)
    for start in range(block, nt, block):
        stop = min(start + block, nt)
        observed[start:stop] = observed[start - block:stop - block] @ power
    h = np.zeros((nt, ny, Gamma.shape[1]))
    h[1:] = observed[:-1] @ Gamma
    return _remember(_RESPONSE_CACHE, key, (h, observed))


def _fft(Phi, Gamma, C, Dz, u, z0):
    runs, nu, nt = u.shape
    h, observed = _impulse_responses(Phi, Gamma, C, nt)
    nfft = scipy.fft.next_fast_len(2 * nt - 1, real=True)
    H_by_pair = np.ascontiguousarray(scipy.fft.rfft(h, n=nfft, axis=0).transpose(1, 2, 0))   # (ny, nu, nf)
    U = scipy.fft.rfft(u, n=nfft, axis=2)                                                 # (runs, nu, nf)
    y = scipy.fft.irfft(np.einsum("rjf,ijf->rif", U, H_by_pair), n=nfft, axis=2)[:, :, :nt]
    return y + np.einsum("ij,rjk->rik", Dz, u) + np.einsum("kin,rn->rik", observed, z0)
