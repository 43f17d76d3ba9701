"""What the forward filter records for the smoother.

`FilterRecorder.attach(navigator)` sets itself as the navigator's recorder; the
navigator hands it to each error-state filter it creates, and the filter calls

    propagated(filter, Phi, dt)      after every covariance propagation (P in filter.P)
    updated(filter, P_prior, dx)     after every accepted update (P after it in filter.P)

and the navigator calls `restarted(filter, block)` when it re-sets a block of the
state (canav.nav.aiding.InsAiding.reset_gnss_bias).

A *step* begins at each propagation and holds the updates until the next one
(canav.post.smoother). `n_sol` is the number of navigator solutions returned so
far, kept by the caller (`count_solution()` after each one): an event recorded
while it is c is contained in solution c and the later ones, not in the
earlier ones (at 100 Hz the measurement work of a sample follows its solution).

Memory: three n x n matrices per step (24 states: 13.8 kB), 0.5 GB per hour of
log at the default 0.1 s covariance interval.
"""

from __future__ import annotations

import math

import numpy as np


class FilterRecorder:
    def __init__(self) -> None:
        self.nav = None
        self.n_sol = 0
        self.t: list[float] = []
        self.count: list[int] = []        # n_sol at the step's start
        self.phi: list[np.ndarray] = []
        self.p_pred: list[np.ndarray | None] = []
        self.p_filt: list[np.ndarray] = []
        self.fb: list[np.ndarray] = []
        self.link: list[bool] = []
        self.events: list[tuple[int, int, np.ndarray]] = []   # (step, n_sol, dx) of every feedback
        self._kf = None
        self.n = None

    def attach(self, navigator) -> "FilterRecorder":
        self.nav = navigator
        navigator.recorder = self
        if getattr(navigator, "kf", None) is not None:
            navigator.kf.recorder = self
        return self

    def count_solution(self) -> None:
        self.n_sol += 1

    # ------------------------------------------------------------ the filter's calls
    def _new_step(self, kf, phi, linked: bool) -> None:
        n = kf.n
        if self.n is None:
            self.n = n
        elif n != self.n:
            raise ValueError(f"the error state changed length ({self.n} -> {n}) within one log")
        t = self.nav.t_last if self.nav is not None and self.nav.t_last is not None else math.nan
        self.t.append(float(t))
        self.count.append(self.n_sol)
        self.phi.append(np.array(phi, dtype=float) if phi is not None else np.eye(n))
        p = kf.P.copy()
        self.p_pred.append(None)           # set by the step's first update, else = p_filt
        self.p_filt.append(p)
        self.fb.append(np.zeros(n))
        self.link.append(linked)
        self._kf = kf

    def propagated(self, kf, phi, dt: float) -> None:
        self._new_step(kf, phi, linked=kf is self._kf)

    def restarted(self, kf, block: slice) -> None:
        """The filter re-set the states of `block`: their nominal and covariance start
        again as a new error process, independent of the past (the GNSS bias at a
        fix-type change). A step of its own whose transition is the identity with
        those rows zero: the other states stay linked across it, the re-set ones
        are cut off from the past (docs/derivations/smoother.md, section 2a)."""
        if kf is not self._kf:
            return                         # no step of this filter yet: nothing to link
        phi = np.eye(kf.n)
        phi[block, :] = 0.0
        self._new_step(kf, phi, linked=True)

    def updated(self, kf, p_prior, dx) -> None:
        if kf is not self._kf:             # an update before the new filter's first propagation
            self._new_step(kf, None, linked=False)
            self.p_filt[-1] = np.array(p_prior, dtype=float)
        k = len(self.t) - 1
        if self.p_pred[k] is None:
            self.p_pred[k] = np.array(p_prior, dtype=float)
        dx = np.asarray(dx, dtype=float)
        if np.isfinite(dx).all():          # the navigator feeds back only finite estimates
            self.fb[k] += dx
            self.events.append((k, self.n_sol, dx.copy()))
        self.p_filt[k] = kf.P.copy()

    # ----------------------------------------------------------------- arrays
    def arrays(self) -> dict:
        """The record as arrays for canav.post.smoother.rts_smooth (plus t, count)."""
        N = len(self.t)
        n = self.n or 0
        p_pred = [pp if pp is not None else pf for pp, pf in zip(self.p_pred, self.p_filt)]
        return dict(t=np.array(self.t), count=np.array(self.count, dtype=np.int64),
                    phi=np.array(self.phi).reshape(N, n, n), p_pred=np.array(p_pred).reshape(N, n, n),
                    p_filt=np.array(self.p_filt).reshape(N, n, n), fb=np.array(self.fb).reshape(N, n),
                    link=np.array(self.link, dtype=bool))
