"""Rollouts' physics in worker processes: commands (B, T, n_joints) in, images (B, d) out, in order.

Each worker builds its own pybullet world from the run's config and runs
:meth:`PrimitiveWorld.observe` on the blocks it is sent; every rollout starts
from a reset arm on a blank canvas, so an image does not depend on which
worker drew it or what it drew before (``tests/test_learn_workers.py``).
Images travel as uint8 (they are 0 or 1), exactly.  Workers ignore SIGINT
and SIGTERM (the main process checkpoints and stops them) and quit when the
main process's end of their pipe closes.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import signal
import traceback
from collections.abc import Callable

import numpy as np

from ..config import RunConfig
from .world import PrimitiveWorld, make_env


def available_cores() -> int:
    """The cores this process may run on (``os.sched_getaffinity``; ``os.cpu_count`` where absent)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


def _serve(conn, cfg: RunConfig) -> None:
    """A worker's loop: (task id, commands) in, (task id, uint8 images) or (None, traceback text) out."""
    from .threads import one_blas_thread

    try:
        with one_blas_thread():
            env = make_env(cfg)
            world = PrimitiveWorld(env)
            while True:
                try:
                    msg = conn.recv()
                except EOFError:
                    return
                if msg is None:
                    return
                tid, A = msg
                conn.send((tid, world.observe(A).astype(np.uint8)))
    except Exception:  # noqa: BLE001 - the main process raises it
        try:
            conn.send((None, traceback.format_exc()))
        except OSError:
            pass


class PhysicsPool:
    """``workers`` processes, each with its own pybullet client built from ``cfg``.

    Call it as a learner's ``observe`` (``pool(A)``: images of every row,
    split across the workers) or :meth:`submit` the look-ahead's blocks, one
    per iteration, and call each returned function for that block's images.
    Use as a context manager: :meth:`close` stops the workers, on errors too.
    """

    def __init__(self, cfg: RunConfig, workers: int) -> None:
        self.d = cfg.canvas.size ** 2
        self._conns, self._procs = [], []
        self._next = 0  # task ids, increasing
        self._early: dict[int, np.ndarray] = {}  # results received before they were asked for
        self._turn = 0  # the worker the next block goes to
        ctx = mp.get_context("spawn")
        # Children inherit ignored signals across exec, so that Ctrl-C reaches only the main process.
        saved = {s: signal.signal(s, signal.SIG_IGN) for s in (signal.SIGINT, signal.SIGTERM)}
        try:
            for _ in range(workers):
                here, there = ctx.Pipe()
                proc = ctx.Process(target=_serve, args=(there, cfg), daemon=True)
                proc.start()
                there.close()
                self._conns.append(here)
                self._procs.append(proc)
        except BaseException:
            self.close()
            raise
        finally:
            for s, h in saved.items():
                signal.signal(s, h)

    @property
    def workers(self) -> int:
        return len(self._procs)

    def _send(self, A: np.ndarray) -> tuple[int, int]:
        w = self._turn
        self._turn = (w + 1) % len(self._conns)
        tid = self._next
        self._next += 1
        try:
            self._conns[w].send((tid, np.ascontiguousarray(A)))
        except OSError:
            raise RuntimeError(f"physics worker {w} stopped unexpectedly.") from None
        return w, tid

    def _wait(self, w: int, tid: int) -> np.ndarray:
        conn = self._conns[w]
        while tid not in self._early:
            try:
                got, images = conn.recv()
            except EOFError:
                raise RuntimeError(f"physics worker {w} stopped unexpectedly.") from None
            if got is None:
                raise RuntimeError(f"physics worker {w} failed:\n{images}")
            self._early[got] = images  # results come in task order per worker; keep those asked for later
        return self._early.pop(tid).astype(np.float64)

    def submit(self, blocks: list[np.ndarray]) -> list[Callable[[], np.ndarray]]:
        """Send each block (B_j, T, n_joints) to the next worker in turn; returns, per block, a function
        that waits for its images (B_j, d)."""
        tasks = [self._send(A) for A in blocks]
        return [lambda w=w, tid=tid: self._wait(w, tid) for w, tid in tasks]

    def __call__(self, A: np.ndarray) -> np.ndarray:
        """Images (B, d) of commands (B, T, n_joints), the rows split evenly across the workers."""
        parts = [p for p in np.array_split(A, len(self._conns)) if p.shape[0]]
        return np.concatenate([wait() for wait in self.submit(parts)]) if parts else np.empty((0, self.d))

    def close(self) -> None:
        """Stop the workers (politely, then by force) and close the pipes."""
        for conn in self._conns:
            try:
                conn.send(None)
            except OSError:
                pass
        for proc in self._procs:
            proc.join(timeout=2.0)
            if proc.is_alive():
                proc.terminate()
                proc.join(timeout=2.0)
        for conn in self._conns:
            conn.close()
        self._conns, self._procs = [], []

    def __enter__(self) -> "PhysicsPool":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
