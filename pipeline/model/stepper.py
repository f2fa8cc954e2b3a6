"""Block-by-block propagation of the exact discretisation, with the state carried across blocks.

:func:`pipeline.model.solve_lti.propagate_sampled` solves a whole signal at once; a stream (the
virtual stand delivers a tenth of a second at a time, for an hour) needs the same recursion cut
into blocks without recomputing the discretisation for every block. :class:`SampledStepper`
discretises once (first-order hold, as ``propagate_sampled`` does), keeps the
modal state between calls, and gives exactly the samples ``propagate_sampled`` gives for the
concatenated input, whatever the block sizes.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from pipeline.arrays import ComplexArray, FloatArray
from pipeline.model.solve_lti import discretise, discretise_modal, modal_decomposition


class SampledStepper:
    """State history of s' = A s + B u for a held input that arrives in successive blocks.

    Parameters
    ----------
    a : ndarray, shape (n, n)
        Continuous system matrix (e.g. from :func:`~pipeline.model.solve_lti.state_space`).
    b : ndarray, shape (n,)
        Continuous input vector.
    dt_s : float
        Sample interval, s.
    initial_state : ndarray, shape (n,), optional
        State at the first sample of the first block (default: rest).
    """

    def __init__(
        self, a: ArrayLike, b: ArrayLike, dt_s: float, initial_state: FloatArray | None = None
    ) -> None:
        self.a, self.b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
        self.n = self.a.shape[0]
        modes = modal_decomposition(self.a)
        phi, g0, g1 = (
            discretise(self.a, self.b, dt_s, "foh")
            if modes is None
            else discretise_modal(modes, self.b, dt_s, "foh")
        )
        self._phi, self._g1 = phi, g1
        # xi[k] = s[k] - G1 u[k] obeys xi[k+1] = Phi xi[k] + gamma u[k] (see propagate_sampled)
        self._gamma = phi @ g1 + g0
        self._s0 = np.zeros(self.n) if initial_state is None else np.asarray(initial_state, float)
        self._xi: FloatArray | None = None  # set from the first input sample
        self._modal = modes is not None
        if modes is not None:
            eigenvalues, vectors, self._inverse, weight = modes
            # real and imaginary parts apart: numpy's complex matmul is ~100x slower here
            self._mix_re, self._mix_im = (vectors * weight).real, (vectors * weight).imag
            self._lam = np.exp(eigenvalues * dt_s)
            self._beta = self._inverse @ self._gamma
            self._eta: ComplexArray | None = None

    def step(self, u: FloatArray) -> FloatArray:
        """States at the samples of the next input block ``u``, shape (n, len(u))."""
        from scipy.signal import lfilter

        u = np.ascontiguousarray(u, dtype=float)
        if u.size == 0:
            return np.empty((self.n, 0))
        if self._xi is None:
            self._xi = self._s0 - self._g1 * u[0]
            if self._modal:
                self._eta = self._inverse @ self._xi
        if not self._modal:
            return self._step_direct(u)
        assert self._eta is not None
        modal = np.empty((self._lam.size, u.size), dtype=complex)
        eta_next = np.empty_like(self._eta)
        for i in range(self._lam.size):
            modal[i], zf = lfilter([0.0, self._beta[i]], [1.0, -self._lam[i]], u, zi=[self._eta[i]])
            eta_next[i] = zf[0]
        self._eta = eta_next
        states = self._recombine(modal)
        states += np.outer(self._g1, u)
        return states

    def _recombine(self, modal: ComplexArray) -> FloatArray:
        """Real states from the kept modal histories (one per conjugate pair)."""
        states: FloatArray = self._mix_re @ modal.real - self._mix_im @ modal.imag
        return states

    def _step_direct(self, u: FloatArray) -> FloatArray:
        assert self._xi is not None
        xi = np.empty((self.n, u.size))
        current = self._xi
        for k in range(u.size):
            xi[:, k] = current
            current = self._phi @ current + self._gamma * u[k]
        self._xi = current
        states: FloatArray = xi + np.outer(self._g1, u)
        return states

    def state_at(self, u_next: float) -> FloatArray:
        """The state at the sample after the last block, given the input there (FOH)."""
        if self._xi is None:
            return self._s0.copy()
        if self._modal:
            assert self._eta is not None
            xi = self._recombine(self._eta[:, None])[:, 0]
        else:
            xi = self._xi
        state: FloatArray = xi + self._g1 * float(u_next)
        return state
