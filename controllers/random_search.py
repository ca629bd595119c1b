"""The learner of section II: random search on the reservoir's initial states (algorithm 1).

Each iteration ``e`` of ``E`` draws a primitive ``k`` and ``P`` perturbations ``delta ~ N(0,
sigma(e/E)^2)``, runs the reservoir from ``x_k ± delta``, lets the world turn the commands (B, T,
n_joints) into images (B, d) (``observe``), scores each image (Kohonen winner, then ``F1`` for goal
``k``, eqs 4 and 6-10) and lets the map learn it (``SearchConfig.update_order``), then moves ``x_k``
by the normalised antithetic step (``schedules.antithetic_step``).

Bit for bit as a plain loop (``tests/test_fast_path.py``), but faster: the coming iterations are drawn
early, in order, and their reservoirs run as one batch of up to :data:`LOOKAHEAD_ROWS` rows until a
``k`` repeats; each filter row's likelihood terms are cached (``free_energy.Likelihood``) until the
map changes it.  An ``observe`` with ``submit(blocks)`` (``fep_bullet.experiments.pool.PhysicsPool``)
runs a batch's blocks elsewhere and returns per block a function that waits for its images.
"""

from __future__ import annotations

import functools
import json
from collections.abc import Callable
from dataclasses import dataclass, fields

import numpy as np

from controllers import kernels, schedules
from controllers.errors import ParameterError, check_interval, check_number
from controllers.free_energy import FreeEnergyConfig, Likelihood, complexity, log_ring_prior
from controllers.kohonen import KohonenConfig, KohonenRing
from controllers.reservoir import Reservoir

__all__ = ["SearchConfig", "KohonenConfig", "FreeEnergyConfig", "Learner", "History", "Observe"]

Observe = Callable[[np.ndarray], np.ndarray]

#: Largest batch (rows) of one look-ahead reservoir run: every even batch up to
#: 32 gives each row the bits of a batch of 2 (``tests/test_fast_path.py``).
LOOKAHEAD_ROWS: int = 32


@dataclass(frozen=True)
class SearchConfig:
    """Random search (algorithm 1 of the paper; docs/FAITHFULNESS.md rows 8-10).

    ``primitives``: n, primitives and Kohonen filters (paper: 50); ``iterations``: E (paper: 20 000);
    ``steps``: T, control steps per primitive (row 10: 100); ``pairs``: antithetic pairs per iteration
    (paper: 1); ``step_size``: lambda of ``x -= lambda (f+ - f-)/s * delta/sigma``, ``step_size_early``
    (None: ``step_size``) its value while e/E < kohonen.freeze_at; ``step_scaling``: along ``delta /
    sigma_high`` (``"probe"``) or ``delta / sigma`` (``"unit"``; docs/RESULTS.md compares them);
    ``update_order``: score each rollout against the map as it stands, then learn it (``"interleaved"``,
    + before -), or learn both (eqs 4-5) before scoring both (``"paper"``, algorithm 1 as printed);
    ``sigma_*``: the search std schedule (``schedules.search_std``); ``x_init_std``: std of the initial
    ``x_k`` (paper: 1); ``scale_rate``: rate of the running mean ``s`` of ``|f+ - f-|``.
    """

    primitives: int = 50
    iterations: int = 20_000
    steps: int = 100
    pairs: int = 1
    step_size: float = 0.05
    step_size_early: float | None = None
    step_scaling: str = "probe"
    update_order: str = "interleaved"
    sigma_high: float = 1.0
    sigma_low: float = 0.01
    sigma_switch: float = 0.75
    sigma_sharpness: float = 20.0
    x_init_std: float = 1.0
    scale_rate: float = 0.01

    def __post_init__(self) -> None:
        check_number("search.primitives", self.primitives, integer=True, minimum=2, strict=False)
        check_number("search.iterations", self.iterations, integer=True, minimum=1, strict=False)
        check_number("search.steps", self.steps, integer=True, minimum=1, strict=False)
        check_number("search.pairs", self.pairs, integer=True, minimum=1, strict=False)
        check_number("search.step_size", self.step_size, strict=False)
        if self.step_size_early is not None:
            check_number("search.step_size_early", self.step_size_early, strict=False)
        check_number("search.sigma_high", self.sigma_high, strict=True)
        check_number("search.sigma_low", self.sigma_low, strict=False)
        if not self.sigma_low <= self.sigma_high:
            raise ParameterError(f"search.sigma_low must be <= search.sigma_high={self.sigma_high!r}, "
                                 f"got {self.sigma_low!r}.")
        check_number("search.sigma_sharpness", self.sigma_sharpness, strict=True)
        check_number("search.x_init_std", self.x_init_std, strict=False)
        if self.step_scaling not in ("unit", "probe"):
            raise ParameterError(f"search.step_scaling must be 'unit' or 'probe', got {self.step_scaling!r}.")
        if self.update_order not in ("interleaved", "paper"):
            raise ParameterError(f"search.update_order must be 'interleaved' or 'paper', "
                                 f"got {self.update_order!r}.")
        check_interval("search.sigma_switch", self.sigma_switch, 0.0, 1.0)
        check_interval("search.scale_rate", self.scale_rate, 0.0, 1.0, open_low=True)

    def sigma(self, f: float) -> float:
        """Search std at training fraction ``f = e/E``."""
        return schedules.search_std(f, high=self.sigma_high, low=self.sigma_low,
                                    switch=self.sigma_switch, sharpness=self.sigma_sharpness)


@dataclass
class History:
    """One row per iteration, preallocated (memory stays flat over the run)."""

    k: np.ndarray
    winners: np.ndarray  # (E, 2P)
    complexity: np.ndarray
    inaccuracy: np.ndarray
    sigma: np.ndarray
    sigma_k: np.ndarray

    @classmethod
    def empty(cls, iterations: int, rollouts: int) -> "History":
        return cls(k=np.full(iterations, -1, dtype=np.int64),
                   winners=np.full((iterations, rollouts), -1, dtype=np.int64),
                   complexity=np.full(iterations, np.nan), inaccuracy=np.full(iterations, np.nan),
                   sigma=np.full(iterations, np.nan), sigma_k=np.full(iterations, np.nan))


@dataclass
class Learner:
    """State and loop of the random search: build it with :meth:`create`, call :meth:`step` E times (or
    :meth:`run`).  ``x``, the Kohonen filters, ``e``, ``scale``, the generator and the history decide the
    rest of the run (see :meth:`state_arrays`)."""

    reservoir: Reservoir
    observe: Observe
    search: SearchConfig
    kohonen_config: KohonenConfig
    fe: FreeEnergyConfig
    rng: np.random.Generator
    x: np.ndarray
    kohonen: KohonenRing
    history: History
    e: int = 0
    scale: float = 0.0
    #: ``objective(O, k) -> f`` (2P,) replaces the free energies the search minimises (controllers/baselines.py).
    objective: Callable[[np.ndarray, int], np.ndarray] | None = None

    @classmethod
    def create(cls, reservoir: Reservoir, observe: Observe, d: int, search: SearchConfig,
               kohonen: KohonenConfig, fe: FreeEnergyConfig, rng: np.random.Generator) -> "Learner":
        """Initial state: ``x_k ~ N(0, x_init_std^2)``, then filters ~ U(init_low, init_high)."""
        n = search.primitives
        x = rng.normal(0.0, search.x_init_std, size=(n, reservoir.n_units))
        ring = KohonenRing.random(n, d, rng, low=kohonen.init_low, high=kohonen.init_high)
        return cls(reservoir, observe, search, kohonen, fe, rng, x, ring, History.empty(search.iterations,
                                                                                          2 * search.pairs))

    def __post_init__(self) -> None:
        n = self.search.primitives
        self.log_priors = np.stack([log_ring_prior(k, n, self.fe.beta, self.fe.cyclic) for k in range(n)])
        self._reset_caches()
        kernels.backend()  # load the compiled kernels now, not inside the first timed iteration

    def _reset_caches(self) -> None:
        """Forget the look-ahead draws and the cached likelihood rows."""
        # Draws (k, delta, sigma, generator state before the draw) of the coming
        # iterations, in order, and for a prefix of them functions giving their images.
        self._queue: list[tuple[int, np.ndarray, float, dict]] = []
        self._ready: list[Callable[[], np.ndarray]] = []
        self.likelihood = Likelihood(self.kohonen.filters, self.fe.eps)

    @property
    def done(self) -> bool:
        return self.e >= self.search.iterations

    def score(self, O: np.ndarray, goals: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Winners, complexity and inaccuracy (nats) of images ``O`` (B, d) for goals (B,), map unchanged.

        The likelihood is taken as the end-of-run metrics always have (``log1p=False``).
        """
        iw = self.kohonen.winners(O)
        loglik = Likelihood(self.kohonen.filters, self.fe.eps, log1p=False)(O)  # (B, n)
        target = iw if self.fe.inaccuracy == "winner" else goals
        return iw, complexity(self.log_priors[goals], iw), -loglik[np.arange(O.shape[0]), target]

    def _fill(self) -> None:
        """Draw ahead, in the plain loop's order, and run the next iterations' reservoirs as one batch.

        The batch stops before an iteration whose ``k`` repeats one in it (that
        ``x_k`` will have moved); that iteration stays queued and opens the next.
        """
        s = self.search
        rng, n_r, q = self.rng, self.reservoir.n_units, self._queue
        rows = 2 * s.pairs
        taken = {entry[0] for entry in q}
        e = self.e + len(q)
        repeat = False
        while len(q) < max(1, LOOKAHEAD_ROWS // rows) and e < s.iterations:
            state = rng.bit_generator.state
            k = int(rng.integers(s.primitives))
            sigma = s.sigma(e / s.iterations)
            q.append((k, rng.normal(0.0, sigma, size=(s.pairs, n_r)), sigma, state))
            e += 1
            if k in taken:
                repeat = True
                break
            taken.add(k)
        m = len(q) - 1 if repeat else len(q)
        U = np.concatenate([np.concatenate([self.x[k] + d, self.x[k] - d]) for k, d, _, _ in q[:m]])
        submit = getattr(self.observe, "submit", None)
        if submit is None:
            A = self.reservoir.run(U, s.steps)
            self._ready = [functools.partial(self.observe, A[j * rows:(j + 1) * rows]) for j in range(m)]
            return
        # One iteration per worker first, so the workers start while the rest runs (any even batch: same bits).
        first = min(m, getattr(self.observe, "workers", 1))
        self._ready = []
        for a, b in ((0, first), (first, m)):
            if b > a:
                A = self.reservoir.run(U[a * rows:b * rows], s.steps)
                self._ready += submit([A[j * rows:(j + 1) * rows] for j in range(b - a)])

    def step(self) -> None:
        """One iteration of algorithm 1."""
        s, e = self.search, self.e
        if e >= s.iterations:
            raise ParameterError(f"the run is complete: all {s.iterations} iterations are done.")
        frac = e / s.iterations
        width = self.kohonen_config.width(frac, s.primitives)
        width_sq, lr_k = width * width, self.kohonen_config.rate(frac)
        if not self._ready:
            self._fill()
        k, delta, sigma, _ = self._queue.pop(0)
        O = self._ready.pop(0)()  # images of x_k + delta, then x_k - delta
        B = O.shape[0]
        f, comp, inacc = np.empty(B), np.empty(B), np.empty(B)
        iws = np.empty(B, dtype=np.int64)
        ring, lik, log_prior = self.kohonen, self.likelihood, self.log_priors[k]
        winner_form = self.fe.inaccuracy == "winner"

        def learn(b: int) -> None:
            if lr_k > 0.0:
                lik.stale(ring.update(O[b], int(iws[b]), width_sq, lr_k))

        def score(b: int) -> None:
            iw = int(iws[b])
            comp[b] = complexity(log_prior, iw)
            inacc[b] = -lik.row(O[b], iw if winner_form else k)
            f[b] = comp[b] + inacc[b]

        for b in range(B):
            iws[b] = ring.winner(O[b])
            if s.update_order == "interleaved":
                score(b)
            learn(b)
        if s.update_order == "paper":  # simulate_kohonen for every rollout, then every free_energy
            for b in range(B):
                score(b)
        if self.objective is not None:
            f = self.objective(O, k)
        P = s.pairs
        mean_abs = float(np.mean(np.abs(f[:P] - f[P:])))
        self.scale = mean_abs if self.scale <= 0.0 else self.scale + s.scale_rate * (mean_abs - self.scale)
        lam = s.step_size
        if s.step_size_early is not None and frac < self.kohonen_config.freeze_at:
            lam = s.step_size_early
        along = sigma if s.step_scaling == "unit" else s.sigma_high
        self.x[k] = schedules.antithetic_step(self.x[k], delta, f[:P], f[P:], along, self.scale, lr=lam)
        h = self.history
        h.k[e], h.winners[e], h.sigma[e], h.sigma_k[e] = k, iws, sigma, width
        h.complexity[e], h.inaccuracy[e] = comp.mean(), inacc.mean()
        self.e = e + 1

    def run(self, until: int | None = None) -> None:
        """Step until iteration ``until`` (default: E)."""
        stop = self.search.iterations if until is None else min(until, self.search.iterations)
        while self.e < stop:
            self.step()

    def evaluate(self) -> dict[str, np.ndarray]:
        """One noise-free rollout of each ``x_k``, scored by :meth:`score`.

        Returns arrays ``images`` (n, d), ``winners``, ``complexity``, ``inaccuracy`` (n,).
        """
        O = self.observe(self.reservoir.run(self.x, self.search.steps))
        iw, comp, inacc = self.score(O, np.arange(self.x.shape[0]))
        return {"images": O, "winners": iw, "complexity": comp, "inaccuracy": inacc}

    _HISTORY = tuple(f.name for f in fields(History))

    def state_arrays(self) -> dict[str, np.ndarray]:
        """Every array that decides the rest of the run (for checkpoints); the generator state as JSON text."""
        state = self._queue[0][3] if self._queue else self.rng.bit_generator.state
        return {"x": self.x.copy(), "filters": self.kohonen.filters.copy(),
                "half_sq": self.kohonen.half_sq.copy(), "e": np.array(self.e),
                "rng_state": np.array(json.dumps(state)), "scale": np.array(self.scale),
                **{f"hist_{key}": getattr(self.history, key).copy() for key in self._HISTORY}}

    def load_state(self, arrays: dict[str, np.ndarray]) -> None:
        """Restore what :meth:`state_arrays` saved (shapes must match this run's config)."""
        n, n_r = self.x.shape
        E, B = self.history.winners.shape
        expect = {"x": (n, n_r), "filters": (n, self.kohonen.d), "half_sq": (n,),
                  **{f"hist_{key}": (E, B) if key == "winners" else (E,) for key in self._HISTORY},
                  "e": (), "scale": ()}
        for key, shape in expect.items():
            if key not in arrays or arrays[key].shape != shape:
                got = arrays[key].shape if key in arrays else "missing"
                raise ParameterError(f"checkpoint array {key!r} has shape {got}, expected {shape}.")
        e = int(arrays["e"])
        if not 0 <= e <= E:
            raise ParameterError(f"checkpoint iteration {e} is outside [0, {E}].")
        self.x = arrays["x"].astype(np.float64).copy()
        self.kohonen = KohonenRing.restore(arrays["filters"], arrays["half_sq"])
        self.e, self.scale = e, float(arrays["scale"])
        for key in self._HISTORY:
            getattr(self.history, key)[...] = arrays[f"hist_{key}"]
        self.rng.bit_generator.state = json.loads(str(arrays["rng_state"]))
        self._reset_caches()
