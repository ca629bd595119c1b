"""Chaining by where the pen goes: the generative model of ``chain --model path``, numpy only.

The agent writes a letter by tracing a *template*, one human sample of it, given as points ``P_0 .. P_N``
spaced ``spacing`` metres apart along its pen path on the canvas, ``P_0`` at the pen's start.

* Hidden state: ``j``, how far along the template the pen has come (``j = 0`` at the start).
* Action: primitive ``k`` run for its first ``t`` control steps; the reservoir restarts from ``x_k`` at each
  use and the next primitive starts where this one stopped, so the agent chooses both which primitive
  comes next and when it starts.
* Outcome: the pen path ``c_0 .. c_t`` in canvas metres (``c_0`` the pen now) and the progress ``j'``.
* Preferences, in nats, with ``d(a, b) = |a - b|^2 / (2 sigma^2)``::

      log p(c, j') = - sum_{i = j+1 .. j'} min_s d(P_i, c_s)        every letter point passed is inked
                     - sum_s w_s min_{i <= j'} d(c_s, P_i)           all ink lies on the letter written so far
                     + kappa (j' - j)                                the letter gets written

  with ``w_s = |c_s - c_{s-1}| / spacing``, the ink of step ``s`` in template points, and ``j' <= j + window``.

The expected free energy of an action is its risk plus its ambiguity.  The forward model is the simulator
itself, rewound after every trial (docs/FAITHFULNESS.md row 16), so the predicted outcome of an action is a
single outcome: the risk is its surprise ``-log p`` and the ambiguity is zero.  ``G(k, t) = min_j' -log p``
(the agent also infers the progress it has made).  :func:`controllers.planning.trace_chain` executes
actions of least ``G``, keeping the best few plans, until no action has ``G < 0`` (nothing left to gain)
or the template is written.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from controllers.errors import ParameterError, check_number

__all__ = ["PathModel", "resample"]


def resample(path: np.ndarray, spacing: float) -> np.ndarray:
    """Points (N + 1, 2) spaced ``spacing`` apart (at most) along a polyline ``path`` (T, 2), ends kept."""
    p = np.asarray(path, dtype=np.float64)
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=1))])
    n = max(1, int(np.ceil(s[-1] / spacing)))
    at = np.linspace(0.0, s[-1], n + 1)
    return np.stack([np.interp(at, s, p[:, 0]), np.interp(at, s, p[:, 1])], axis=1)


@dataclass(frozen=True)
class PathModel:
    """The preferences above for one template: ``points`` (N + 1, 2) m, ``spacing`` m between them,
    ``sigma`` m (the pen's tolerance), ``kappa`` nats per template point written, ``window`` (points the
    pen may advance in one action) and ``min_steps`` (the shortest action, control steps)."""

    points: np.ndarray
    spacing: float
    sigma: float
    kappa: float = 1.0
    window: int = 40
    min_steps: int = 3

    def __post_init__(self) -> None:
        p = np.asarray(self.points, dtype=np.float64)
        if p.ndim != 2 or p.shape[1] != 2 or p.shape[0] < 2 or not np.all(np.isfinite(p)):
            raise ParameterError(f"tracing.points must be a finite array of shape (N + 1, 2) with N >= 1, "
                                 f"got shape {p.shape}.")
        for name in ("spacing", "sigma", "kappa"):
            check_number(f"tracing.{name}", getattr(self, name))
        for name in ("window", "min_steps"):
            check_number(f"tracing.{name}", getattr(self, name), integer=True)
        p.setflags(write=False)
        object.__setattr__(self, "points", p)

    @property
    def end(self) -> int:
        """The index ``N`` of the template's last point: the letter is written when ``j`` reaches it."""
        return self.points.shape[0] - 1

    def surprise(self, pens: np.ndarray, j: int) -> np.ndarray:
        """``-log p`` (nats) of running on to each step ``t`` with progress ``j + a``, for pen paths ``pens``
        (B, T + 1, 2) from the pen now: shape (B, T + 1, A), ``A = min(window, N - j) + 1``; steps
        ``t < min_steps`` are +inf."""
        return self._terms(pens, j)[0]

    def _terms(self, pens: np.ndarray, j: int) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`surprise`, and ``d(c_t, P_j+a)`` of each pen point to each template point ahead (B, T + 1, A)."""
        P = self.points
        hi = min(P.shape[0], j + self.window + 1)
        c = np.asarray(pens, dtype=np.float64)
        flat = c.reshape(-1, 2)
        near = P[:hi]
        d = (np.square(flat).sum(axis=1)[:, None] + np.square(near).sum(axis=1)[None, :] - 2.0 * flat @ near.T)
        np.maximum(d, 0.0, out=d)
        d *= 0.5 / self.sigma ** 2
        d = d.reshape(c.shape[0], c.shape[1], hi)
        ahead = d[:, :, j:]
        # All ink lies on the letter written so far: the nearest of P_0 .. P_j' to each pen point.
        on_letter = np.minimum.accumulate(ahead, axis=2)
        if j > 0:
            np.minimum(on_letter, d[:, :, :j].min(axis=2, keepdims=True), out=on_letter)
        ink = np.zeros(c.shape[:2])
        ink[:, 1:] = np.linalg.norm(np.diff(c, axis=1), axis=2) / self.spacing
        stray = np.cumsum(on_letter * ink[:, :, None], axis=1)
        # Every letter point passed is inked: the nearest pen point so far to each of P_j+1 .. P_j'.
        covered = np.minimum.accumulate(ahead, axis=1)
        missed = np.cumsum(covered, axis=2) - covered[:, :, :1]
        g = missed + stray - self.kappa * np.arange(ahead.shape[2])
        g[:, :self.min_steps] = np.inf
        return g, ahead

    def progress(self, pens: np.ndarray, j: int) -> tuple[np.ndarray, np.ndarray]:
        """Where the pen is along the template after each step, and the surprise of getting there: two arrays
        (B, T + 1), the progress ``j'`` and ``G = -log p(c_0..t, j')``.

        The agent follows its pen along the template step by step: from ``j`` the progress moves to the
        template point nearest the pen among the next ``3 sigma`` of arc, while the pen is within ``3 sigma``
        of one; where the pen has left the letter it holds, and it jumps to the nearest point ahead (within
        ``window``) once the pen is back within ``3 sigma`` of the letter.  So a stretch passed badly still
        counts as passed, a stroke drawn back over an earlier one is followed in order, and the progress is
        where the pen is, never ahead of it (as the least surprise over ``j'`` may be, by up to ``sqrt(2)
        sigma``).  The surprise is the one of that progress."""
        g, ahead = self._terms(pens, j)
        B, steps, A = ahead.shape
        step = int(np.ceil(3.0 * self.sigma / self.spacing))
        at = np.zeros((B, steps), dtype=np.intp)
        cur = np.zeros(B, dtype=np.intp)
        rows = np.arange(B)
        lanes = np.arange(A)
        for t in range(1, steps):
            d = ahead[:, t]
            behind = lanes[None, :] < cur[:, None]
            near = np.where(behind | (lanes[None, :] > (cur + step)[:, None]), np.inf, d)
            k = np.argmin(near, axis=1)
            close = near[rows, k] <= 4.5                          # d = |c - P|^2 / 2 sigma^2 <= 9 / 2
            far = np.where(behind, np.inf, d)
            kf = np.argmin(far, axis=1)
            back_on = ~close & (far[rows, kf] <= 4.5)
            cur = np.where(close, k, np.where(back_on, kf, cur))
            at[:, t] = cur
        return j + at, np.take_along_axis(g, at[..., None], axis=2)[..., 0]

    def options(self, pens: np.ndarray, j: int, count: int = 2, apart: int = 10) -> list[list[tuple[float, int, int]]]:
        """For each pen path of ``pens`` (B, T + 1, 2), its ``count`` best actions ``(G, t, j')``, best first,
        durations at least ``apart`` steps apart; ``j'`` and ``G`` as :meth:`progress` gives them."""
        where, g = self.progress(pens, j)
        order = np.argsort(g, axis=1, kind="stable")
        out = []
        for b in range(g.shape[0]):
            mine: list[tuple[float, int, int]] = []
            for t in order[b]:
                if not np.isfinite(g[b, t]) or len(mine) == count:
                    break
                if all(abs(int(t) - u) >= apart for _, u, _ in mine):
                    mine.append((float(g[b, t]), int(t), int(where[b, t])))
            out.append(mine)
        return out
