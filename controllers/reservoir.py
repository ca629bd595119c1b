"""Random recurrent network (echo-state reservoir) that turns an initial state into commands.

The reservoir follows equations (1)-(3) of Annabi, Pitti & Quoy (2020)::

    u(t) = (1 - 1/tau) u(t-1) + (1/tau) W_r r(t-1)
    r(t) = tanh(u(t))
    a(t) = tanh(W_o r(t))

The activation signal ``x`` of a primitive is the initial pre-activation
``u(0)``; no input enters the network afterwards.  Time is counted in control
steps (dimensionless): ``tau`` is expressed in steps.

Two initialisations of the recurrent weights are offered:

``"laje"`` (default)
    Non-null coefficients ~ N(0, sigma_r2 / (p_connect * n_units)), the scaling
    of Laje & Buonomano (2013).  The circular law puts the spectral radius
    near ``sqrt(sigma_r2)`` (1.22; measured 1.25-1.49 over seeds 0-4 with the
    paper's values) and the activity is self-sustained over an episode.
``"literal"``
    Non-null coefficients ~ N(0, sigma_r2 / n_units), the formula printed in
    the paper.  The spectral radius is then near
    ``sqrt(p_connect * sigma_r2)`` (0.39; measured 0.40-0.47) and the
    activity dies out within an episode (mean |r| ~ 4e-4 after 100 steps).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from controllers.errors import ParameterError

__all__ = ["INITS", "ReservoirConfig", "Reservoir"]

#: The recurrent-weight initialisations understood by :class:`ReservoirConfig`.
INITS: frozenset[str] = frozenset({"laje", "literal"})


def _is_int(value: object) -> bool:
    return isinstance(value, (int, np.integer)) and not isinstance(value, (bool, np.bool_))


def _is_real(value: object) -> bool:
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(
        value, (bool, np.bool_)
    )


@dataclass(frozen=True)
class ReservoirConfig:
    """Hyper-parameters of the reservoir; the defaults are the paper's.

    Parameters
    ----------
    n_units : int
        Number of recurrent units ``n_r`` (>= 1).
    tau : float
        Time constant of the leaky integration, in control steps (>= 1).
    p_connect : float
        Probability ``p_r`` that a recurrent coefficient is non-null, in (0, 1].
    sigma_r2 : float
        Variance factor ``sigma_r^2`` of the recurrent weights (> 0); see the
        module docstring for how ``init`` scales it.
    init : str
        ``"laje"`` (default) or ``"literal"``.
    sigma_o2 : float
        Variance factor ``sigma_o^2`` of the readout weights (> 0).
    readout_init : str
        ``"laje"`` (default): readout variance ``sigma_o2 / n_units``, the
        readout scaling of Laje & Buonomano (2013), whose initialisation the
        paper cites; ``"literal"``: variance ``sigma_o2`` as printed.  With the
        literal readout (``sigma_o^2 = 1``) the pre-activation ``W_o r`` has a
        std of about 3 and half of all commands are saturated (``|a| > 0.95``);
        the search then drives primitives to the few noise-robust bang-bang
        strokes and the repertoire collapses (see docs/RESULTS.md).
    seed : int
        Seed of ``np.random.default_rng`` that draws the weights (>= 0).

    Raises
    ------
    ParameterError
        At construction, if a field is out of range (see :meth:`validate`).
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
        self.validate()

    def validate(self) -> None:
        """Check every field.

        Raises
        ------
        ParameterError
            Naming the first invalid field and its value.
        """
        if not _is_int(self.n_units) or self.n_units < 1:
            raise ParameterError(f"reservoir.n_units must be an integer >= 1, got {self.n_units!r}.")
        if not _is_real(self.tau) or not math.isfinite(self.tau) or self.tau < 1:
            raise ParameterError(f"reservoir.tau must be a finite number >= 1, got {self.tau!r}.")
        if not _is_real(self.p_connect) or not 0.0 < self.p_connect <= 1.0:
            raise ParameterError(f"reservoir.p_connect must be in (0, 1], got {self.p_connect!r}.")
        if not _is_real(self.sigma_r2) or not math.isfinite(self.sigma_r2) or self.sigma_r2 <= 0:
            raise ParameterError(f"reservoir.sigma_r2 must be a finite number > 0, got {self.sigma_r2!r}.")
        if self.init not in INITS:
            raise ParameterError(f"reservoir.init must be 'laje' or 'literal', got {self.init!r}.")
        if not _is_real(self.sigma_o2) or not math.isfinite(self.sigma_o2) or self.sigma_o2 <= 0:
            raise ParameterError(f"reservoir.sigma_o2 must be a finite number > 0, got {self.sigma_o2!r}.")
        if self.readout_init not in INITS:
            raise ParameterError(f"reservoir.readout_init must be 'laje' or 'literal', got {self.readout_init!r}.")
        if not _is_int(self.seed) or self.seed < 0:
            raise ParameterError(f"reservoir.seed must be an integer >= 0, got {self.seed!r}.")

    @property
    def readout_variance(self) -> float:
        """Variance of the readout coefficients under ``readout_init``."""
        if self.readout_init == "laje":
            return self.sigma_o2 / self.n_units
        return self.sigma_o2

    @property
    def recurrent_variance(self) -> float:
        """Variance of the non-null recurrent coefficients under ``init`` (dimensionless)."""
        if self.init == "laje":
            return self.sigma_r2 / (self.p_connect * self.n_units)
        return self.sigma_r2 / self.n_units


class Reservoir:
    """Leaky-tanh recurrent network with a fixed random readout.

    Parameters
    ----------
    config : ReservoirConfig
        Hyper-parameters, including the seed.
    n_outputs : int
        Number of command channels ``n_o`` (2 joint velocities for the arm).

    Attributes
    ----------
    config : ReservoirConfig
    n_outputs : int
    W_r : np.ndarray, shape (n_units, n_units), float64, read-only
        Recurrent weights.
    W_o : np.ndarray, shape (n_outputs, n_units), float64, read-only
        Readout weights.

    Notes
    -----
    The weights are drawn from ``np.random.default_rng(config.seed)`` in this
    order, so that a reservoir is fully determined by ``(config, n_outputs)``:

    1. the connection mask, ``rng.random((n_units, n_units)) < p_connect``;
    2. a full matrix ``Z = rng.standard_normal((n_units, n_units))``; the
       recurrent weights are ``W_r = mask * sqrt(var) * Z`` (entries of ``Z``
       outside the mask are drawn and discarded; self-connections are allowed);
    3. ``W_o = sqrt(readout_variance) * rng.standard_normal((n_outputs, n_units))``.

    Because the mask and ``Z`` do not depend on ``p_connect`` or the variance,
    ``W_r`` does not depend on ``n_outputs``, and masks are nested when only
    ``p_connect`` grows.

    The weight arrays are read-only because :meth:`run` caches ``W_r.T / tau``
    and ``W_o.T``; build a new reservoir (e.g. with :meth:`from_weights`) to
    change them.
    """

    __slots__ = ("config", "n_outputs", "W_r", "W_o", "_leak", "_WrT_tau", "_WoT", "_scratch")

    def __init__(self, config: ReservoirConfig, n_outputs: int) -> None:
        if not isinstance(config, ReservoirConfig):
            raise ParameterError(f"reservoir.config must be a ReservoirConfig, got {type(config).__name__}.")
        if not _is_int(n_outputs) or n_outputs < 1:
            raise ParameterError(f"reservoir.n_outputs must be an integer >= 1, got {n_outputs!r}.")
        n = config.n_units
        rng = np.random.default_rng(config.seed)
        mask = rng.random((n, n)) < config.p_connect
        z = rng.standard_normal((n, n))
        W_r = np.where(mask, math.sqrt(config.recurrent_variance) * z, 0.0)
        W_o = math.sqrt(config.readout_variance) * rng.standard_normal((int(n_outputs), n))
        self._set(config, W_r, W_o)

    @classmethod
    def from_weights(cls, W_r: np.ndarray, W_o: np.ndarray, config: ReservoirConfig) -> Reservoir:
        """Build a reservoir from saved weights instead of drawing them.

        Parameters
        ----------
        W_r : array_like, shape (n_units, n_units)
            Recurrent weights; copied to float64.
        W_o : array_like, shape (n_outputs, n_units)
            Readout weights; copied to float64.
        config : ReservoirConfig
            Its ``n_units`` must match the weights; its ``tau`` is used by the
            dynamics.  The seed and variance fields are kept for the record only.

        Returns
        -------
        Reservoir

        Raises
        ------
        ParameterError
            If a shape does not match ``config.n_units`` or a weight is not finite.
        """
        if not isinstance(config, ReservoirConfig):
            raise ParameterError(f"reservoir.config must be a ReservoirConfig, got {type(config).__name__}.")
        n = config.n_units
        W_r = np.array(W_r, dtype=np.float64, copy=True)
        W_o = np.array(W_o, dtype=np.float64, copy=True)
        if W_r.shape != (n, n):
            raise ParameterError(f"reservoir.W_r must have shape ({n}, {n}), got {W_r.shape}.")
        if W_o.ndim != 2 or W_o.shape[0] < 1 or W_o.shape[1] != n:
            raise ParameterError(f"reservoir.W_o must have shape (n_outputs, {n}), got {W_o.shape}.")
        if not np.isfinite(W_r).all():
            raise ParameterError("reservoir.W_r must be finite, got a NaN or infinite coefficient.")
        if not np.isfinite(W_o).all():
            raise ParameterError("reservoir.W_o must be finite, got a NaN or infinite coefficient.")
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

    def __repr__(self) -> str:
        return f"Reservoir(config={self.config!r}, n_outputs={self.n_outputs})"

    def spectral_radius(self) -> float:
        """Largest modulus of the eigenvalues of ``W_r`` (dimensionless)."""
        return float(np.max(np.abs(np.linalg.eigvals(self.W_r))))

    def _prepare(self, x0: np.ndarray, T: int) -> tuple[np.ndarray, bool]:
        if not _is_int(T) or T < 1:
            raise ParameterError(f"reservoir.run T must be an integer >= 1, got {T!r}.")
        x0 = np.asarray(x0, dtype=np.float64)
        n = self.config.n_units
        single = x0.ndim == 1
        if x0.shape[-1:] != (n,) or x0.ndim not in (1, 2):
            raise ParameterError(f"reservoir.run x0 must have shape ({n},) or (B, {n}), got {x0.shape}.")
        if not np.isfinite(x0).all():
            raise ParameterError("reservoir.run x0 must be finite, got a NaN or infinite value.")
        return (x0[None, :] if single else x0), single

    def _integrate(self, U0: np.ndarray, T: int, R: np.ndarray, first: int) -> None:
        """Write r(first .. T) of the rows of ``U0`` (B, n) into ``R`` (T + 1 - first, B, n).

        ``first`` is 0 (also store r(0) = tanh(u(0))) or 1.  Each step costs one
        matrix product over the batch and three in-place element-wise calls.
        """
        leak = self._leak
        W = self._WrT_tau
        u = U0.copy()
        tmp = np.empty_like(u)
        dot, tanh, multiply, add = np.dot, np.tanh, np.multiply, np.add
        if first == 0:
            r = tanh(u, out=R[0])
            j0 = 1
        else:
            r = tanh(u)
            j0 = 0
        for j in range(j0, T + 1 - first):
            dot(r, W, out=tmp)  # (1/tau) W_r r(t-1), one row per batch element
            multiply(u, leak, out=u)
            add(u, tmp, out=u)
            r = tanh(u, out=R[j])

    def run(self, x0: np.ndarray, T: int) -> np.ndarray:
        """Generate the commands a(1..T) of one or several primitives.

        Parameters
        ----------
        x0 : array_like, shape (n_units,) or (B, n_units)
            Initial pre-activation u(0) (the activation signal), dimensionless.
        T : int
            Number of control steps (>= 1).

        Returns
        -------
        np.ndarray, shape (T, n_outputs) or (B, T, n_outputs), float64
            Commands a(1..T), C-contiguous, each in (-1, 1) (dimensionless; the
            caller scales them, e.g. by a maximum joint speed in rad/s).  Row
            ``t - 1`` holds a(t).  In float64 a command rounds to exactly +-1
            when ``|W_o r(t)|`` exceeds about 19.

        Raises
        ------
        ParameterError
            If ``T`` < 1, or ``x0`` has the wrong shape or is not finite.

        Notes
        -----
        All rows of a batch are integrated together: one matrix product per
        step over the batch, and one readout product over all the stored
        r(1..T) at the end.  Results are deterministic for a given input.  A
        batch row agrees with a single run of the same ``x0`` to rounding
        (measured ~2e-15, tested to 1e-12), but bit-identity is not
        guaranteed: BLAS may pick different kernels for different batch sizes.

        The r(t) history lives in a scratch buffer kept between calls of the
        same ``(T, B)``; one reservoir must therefore not run in two threads
        at once.  The returned array is always new.
        """
        U0, single = self._prepare(x0, T)
        B, n = U0.shape
        R = self._scratch
        if R is None or R.shape != (T, B, n):
            # Reused between calls of the same shape: a fresh buffer of this
            # size would be page-faulted in at every call.
            R = self._scratch = np.empty((T, B, n))
        self._integrate(U0, T, R, first=1)
        A = np.dot(R.reshape(T * B, n), self._WoT)
        np.tanh(A, out=A)
        if single:
            return A
        return np.ascontiguousarray(A.reshape(T, B, self.n_outputs).transpose(1, 0, 2))

    def states(self, x0: np.ndarray, T: int) -> np.ndarray:
        """Reservoir activities r(0..T), for tests and diagnostics.

        Parameters
        ----------
        x0 : array_like, shape (n_units,) or (B, n_units)
            Initial pre-activation u(0).
        T : int
            Number of control steps (>= 1).

        Returns
        -------
        np.ndarray, shape (T + 1, n_units) or (B, T + 1, n_units), float64
            Row ``t`` holds r(t) = tanh(u(t)); row 0 is tanh(x0).
        """
        U0, single = self._prepare(x0, T)
        B, n = U0.shape
        R = np.empty((T + 1, B, n))
        self._integrate(U0, T, R, first=0)
        return R[:, 0] if single else np.ascontiguousarray(R.transpose(1, 0, 2))
