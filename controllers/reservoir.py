"""Random recurrent network (echo-state reservoir) that turns an initial state into commands.

Equations (1)-(3) of the paper, time in control steps (``tau`` in steps)::

    u(t) = (1 - 1/tau) u(t-1) + (1/tau) W_r r(t-1)
    r(t) = tanh(u(t))
    a(t) = tanh(W_o r(t))

A primitive's activation signal ``x`` is the initial pre-activation ``u(0)``;
no input enters afterwards.  Non-null recurrent coefficients are drawn with
variance ``sigma_r2 / (p_connect n_units)`` (``init="laje"``, the scaling of
Laje & Buonomano 2013: self-sustained activity) or ``sigma_r2 / n_units`` as
printed (``"literal"``: the activity dies out within an episode);
docs/FAITHFULNESS.md rows 1 and 1b, measured values in docs/INVESTIGATIONS.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from controllers.errors import ParameterError, check_interval, check_number

__all__ = ["INITS", "ReservoirConfig", "Reservoir"]

#: The weight initialisations understood by :class:`ReservoirConfig`.
INITS: frozenset[str] = frozenset({"laje", "literal"})


@dataclass(frozen=True)
class ReservoirConfig:
    """Hyper-parameters of the reservoir; the defaults are the paper's.  Checked at construction.

    ``n_units`` (>= 1); ``tau``, leak time constant in control steps (>= 1); ``p_connect``, probability of a
    non-null recurrent coefficient, in (0, 1]; ``sigma_r2``, ``sigma_o2``: variance factors (> 0) of the
    recurrent and readout weights; ``init``, ``readout_init``: ``"laje"`` (variance divided by ``p_connect
    n_units``, resp. ``n_units``) or ``"literal"`` (as printed; docs/INVESTIGATIONS.md compares them); ``seed`` of
    the weights' generator (>= 0).
    """

    n_units: int = 100
    tau: float = 10.0
    p_connect: float = 0.1
    sigma_r2: float = 1.5
    init: str = "laje"
    sigma_o2: float = 1.0
    seed: int = 0
    readout_init: str = "laje"

    def __post_init__(self) -> None:
        check_number("reservoir.n_units", self.n_units, integer=True, minimum=1, strict=False)
        check_number("reservoir.tau", self.tau, minimum=1, strict=False)
        check_interval("reservoir.p_connect", self.p_connect, 0.0, 1.0, open_low=True)
        check_number("reservoir.sigma_r2", self.sigma_r2)
        check_number("reservoir.sigma_o2", self.sigma_o2)
        check_number("reservoir.seed", self.seed, integer=True, strict=False)
        for name in ("init", "readout_init"):
            if getattr(self, name) not in INITS:
                raise ParameterError(f"reservoir.{name} must be 'laje' or 'literal', got {getattr(self, name)!r}.")


class Reservoir:
    """Leaky-tanh recurrent network with a fixed random readout of ``n_outputs`` command channels.

    The weights come from ``np.random.default_rng(config.seed)`` in this order: the mask ``rng.random((n, n))
    < p_connect``; ``Z = rng.standard_normal((n, n))``, ``W_r = mask * sqrt(v_r) * Z`` (self-connections
    allowed); then ``W_o = sqrt(v_o) * rng.standard_normal((n_outputs, n))``, the variances as
    :class:`ReservoirConfig` gives them.  So ``W_r`` does not depend on ``n_outputs``, and masks are nested as
    ``p_connect`` grows.  ``W_r`` (n, n) and ``W_o`` (n_outputs, n) are read-only, since :meth:`run` caches
    ``W_r.T / tau`` and ``W_o.T``.
    """

    __slots__ = ("config", "n_outputs", "W_r", "W_o", "_leak", "_WrT_tau", "_WoT", "_scratch")

    def __init__(self, config: ReservoirConfig, n_outputs: int) -> None:
        n = config.n_units
        rng = np.random.default_rng(config.seed)
        mask = rng.random((n, n)) < config.p_connect
        z = rng.standard_normal((n, n))
        recurrent = config.sigma_r2 / (config.p_connect * n if config.init == "laje" else n)
        readout = config.sigma_o2 / n if config.readout_init == "laje" else config.sigma_o2
        W_r = np.where(mask, math.sqrt(recurrent) * z, 0.0)
        W_o = math.sqrt(readout) * rng.standard_normal((int(n_outputs), n))
        self._set(config, W_r, W_o)

    @classmethod
    def from_weights(cls, W_r: np.ndarray, W_o: np.ndarray, config: ReservoirConfig) -> Reservoir:
        """A reservoir of saved weights ``W_r`` (n_units, n_units) and ``W_o`` (n_outputs, n_units), copied.

        ``config.n_units`` must match them and its ``tau`` drives the dynamics;
        its seed and variances are kept for the record.  A wrong shape or a
        non-finite weight raises ``ParameterError`` (this reads files).
        """
        n = config.n_units
        W_r = np.array(W_r, dtype=np.float64, copy=True)
        W_o = np.array(W_o, dtype=np.float64, copy=True)
        if W_r.shape != (n, n):
            raise ParameterError(f"reservoir.W_r must have shape ({n}, {n}), got {W_r.shape}.")
        if W_o.ndim != 2 or W_o.shape[0] < 1 or W_o.shape[1] != n:
            raise ParameterError(f"reservoir.W_o must have shape (n_outputs, {n}), got {W_o.shape}.")
        for name, W in (("W_r", W_r), ("W_o", W_o)):
            if not np.isfinite(W).all():
                raise ParameterError(f"reservoir.{name} must be finite, got a NaN or infinite coefficient.")
        self = cls.__new__(cls)
        self._set(config, W_r, W_o)
        return self

    def _set(self, config: ReservoirConfig, W_r: np.ndarray, W_o: np.ndarray) -> None:
        self.config = config
        self.n_outputs = int(W_o.shape[0])
        W_r.flags.writeable = False
        W_o.flags.writeable = False
        self.W_r = W_r
        self.W_o = W_o
        tau = float(config.tau)
        # A 0-d array: multiplying by it is cheaper than by a Python float.
        self._leak = np.array(1.0 - 1.0 / tau)
        # r @ (W_r.T / tau) == (1/tau) W_r r for row vectors r, up to rounding.
        self._WrT_tau = np.ascontiguousarray(W_r.T) / tau
        self._WoT = np.ascontiguousarray(W_o.T)
        self._scratch: np.ndarray | None = None

    @property
    def n_units(self) -> int:
        """Number of recurrent units."""
        return self.config.n_units

    def spectral_radius(self) -> float:
        """Largest modulus of the eigenvalues of ``W_r`` (dimensionless)."""
        return float(np.max(np.abs(np.linalg.eigvals(self.W_r))))

    @staticmethod
    def _prepare(x0: np.ndarray) -> tuple[np.ndarray, bool]:
        x0 = np.asarray(x0, dtype=np.float64)
        return (x0[None, :] if x0.ndim == 1 else x0), x0.ndim == 1

    def _integrate(self, U0: np.ndarray, T: int, R: np.ndarray, first: int) -> None:
        """Write r(first .. T) of the rows of ``U0`` (B, n) into ``R`` (T + 1 - first, B, n); ``first`` is 0 or 1."""
        leak = self._leak
        W = self._WrT_tau
        u = U0.copy()
        tmp = np.empty_like(u)
        dot, tanh, multiply, add = np.dot, np.tanh, np.multiply, np.add
        r = tanh(u) if first else tanh(u, out=R[0])
        for j in range(1 - first, T + 1 - first):
            dot(r, W, out=tmp)  # (1/tau) W_r r(t-1), one row per batch element
            multiply(u, leak, out=u)
            add(u, tmp, out=u)
            r = tanh(u, out=R[j])

    def run(self, x0: np.ndarray, T: int) -> np.ndarray:
        """Commands a(1..T) in (-1, 1) from ``x0`` = u(0) (n_units,) or (B, n_units): shape (T, n_outputs) or
        (B, T, n_outputs), a new C-contiguous float64 array; ``T >= 1``.

        A batch row agrees with a single run to ~1e-15 (BLAS may pick other
        kernels for other batch sizes).  r(t) lives in a scratch buffer kept
        between calls of one shape, so a reservoir must not run in two threads.
        """
        U0, single = self._prepare(x0)
        B, n = U0.shape
        R = self._scratch
        if R is None or R.shape != (T, B, n):  # a fresh buffer would be page-faulted in at every call
            R = self._scratch = np.empty((T, B, n))
        self._integrate(U0, T, R, first=1)
        A = np.dot(R.reshape(T * B, n), self._WoT)
        np.tanh(A, out=A)
        return A if single else np.ascontiguousarray(A.reshape(T, B, self.n_outputs).transpose(1, 0, 2))

    def states(self, x0: np.ndarray, T: int) -> np.ndarray:
        """Activities r(0..T) (row 0 is tanh(x0)), shape (T + 1, n_units) or (B, T + 1, n_units)."""
        U0, single = self._prepare(x0)
        B, n = U0.shape
        R = np.empty((T + 1, B, n))
        self._integrate(U0, T, R, first=0)
        return R[:, 0] if single else np.ascontiguousarray(R.transpose(1, 0, 2))
