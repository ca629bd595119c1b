"""Rollouts' physics in worker processes, each with its own pybullet world, the results used in order.

:class:`PhysicsPool` (learning): commands (B, T, n_joints) in, images (B, d) out, each rollout from a reset
arm on a blank canvas, so an image does not depend on which worker drew it (``tests/test_learn_workers.py``).
:class:`ChainPool` (chaining): a :class:`controllers.chaining.ChainWorld` whose candidate trials run in the
workers; every worker repeats the planner's snapshots, restores and executed runs, so it holds the main
world's state (its executed images are checked against the main one's; ``tests/test_chain_workers.py``).

Images travel as uint8 when they are 0 or 1, exactly.  Workers ignore SIGINT and SIGTERM (the main process
checkpoints and stops them) and quit when the main process's end of their pipe closes.
"""

from __future__ import annotations

import contextlib
import multiprocessing as mp
import signal
import traceback
from collections.abc import Callable, Iterator
from typing import Any

import numpy as np

from ..canvas import CanvasConfig
from ..config import RunConfig
from .common import chain_env
from .threads import one_blas_thread
from .world import EnvWorld, PrimitiveWorld, make_env


def _loop(conn, build: Callable[[], Any], handle: Callable[[Any, tuple], None]) -> None:
    """A worker's life: ``world = build()``, then ``handle(world, msg)`` for every message until None or a
    closed pipe, with one BLAS thread; an error goes back as (None, traceback text), for the main to raise."""
    try:
        with one_blas_thread():
            world = build()
            for msg in iter(conn.recv, None):
                handle(world, msg)
    except EOFError:  # the main process's end of the pipe closed
        return
    except Exception:  # noqa: BLE001 - the main process raises it
        with contextlib.suppress(OSError):
            conn.send((None, traceback.format_exc()))


def _serve(conn, cfg: RunConfig) -> None:
    """A physics worker: (task id, commands) in, (task id, uint8 images) out."""
    def observe(world: PrimitiveWorld, msg: tuple) -> None:
        tid, A = msg
        conn.send((tid, world.observe(A).astype(np.uint8)))

    _loop(conn, lambda: PrimitiveWorld(make_env(cfg)), observe)


class _Workers:
    """What both pools share: ``workers`` spawned processes ``target(conn, *args)`` and their pipes, stopped by
    :meth:`close` or on leaving a ``with`` block, on errors too."""

    _kind = "physics"  # the workers' name in errors

    def __init__(self, target, args: tuple, workers: int) -> None:
        self._conns: list = []
        self._procs: list = []
        self._next = 0  # task ids (and the chaining pool's snapshot ids), increasing
        self._early: dict[int, np.ndarray] = {}  # results received before they were asked for, by task id
        ctx = mp.get_context("spawn")
        # Children inherit ignored signals across exec, so that Ctrl-C reaches only the main process.
        saved = {s: signal.signal(s, signal.SIG_IGN) for s in (signal.SIGINT, signal.SIGTERM)}
        try:
            for _ in range(workers):
                here, there = ctx.Pipe()
                proc = ctx.Process(target=target, args=(there, *args), daemon=True)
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
    def pids(self) -> list[int]:
        return [p.pid for p in self._procs]

    def _send(self, w: int, msg: tuple) -> None:
        try:
            self._conns[w].send(msg)
        except OSError:
            raise RuntimeError(f"{self._kind} worker {w} stopped unexpectedly.") from None

    def _wait(self, w: int, tid: int) -> np.ndarray:
        """The images of task ``tid`` from worker ``w``, float64 (results come in task order per worker)."""
        conn = self._conns[w]
        while tid not in self._early:
            try:
                got, images = conn.recv()
            except (EOFError, OSError):  # a closed or reset pipe: the worker is gone
                raise RuntimeError(f"{self._kind} worker {w} stopped unexpectedly.") from None
            if got is None:
                raise RuntimeError(f"{self._kind} worker {w} failed:\n{images}")
            self._early[got] = images
        return self._early.pop(tid).astype(np.float64)

    def close(self) -> None:
        """Stop the workers (politely, then by force) and close the pipes."""
        for conn in self._conns:
            with contextlib.suppress(OSError):
                conn.send(None)
        for proc in self._procs:
            proc.join(timeout=2.0)
            if proc.is_alive():
                proc.terminate()
                proc.join(timeout=2.0)
        for conn in self._conns:
            conn.close()
        self._conns, self._procs = [], []

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class PhysicsPool(_Workers):
    """``workers`` processes, each with its own pybullet client built from ``cfg``: a learner's ``observe``
    (``pool(A)``: images of every row, split across the workers), or :meth:`submit` the look-ahead's blocks,
    one per iteration, and call each returned function for that block's images."""

    def __init__(self, cfg: RunConfig, workers: int) -> None:
        self.d = cfg.canvas.size ** 2
        self._turn = 0  # the worker the next block goes to
        super().__init__(_serve, (cfg,), workers)

    def _submit(self, A: np.ndarray) -> Callable[[], np.ndarray]:
        w, tid = self._turn, self._next
        self._turn, self._next = (w + 1) % len(self._conns), tid + 1
        self._send(w, (tid, np.ascontiguousarray(A)))
        return lambda: self._wait(w, tid)

    def submit(self, blocks: list[np.ndarray]) -> list[Callable[[], np.ndarray]]:
        """Send each block (B_j, T, n_joints) to the next worker in turn; returns, per block, a function
        that waits for its images (B_j, d)."""
        return [self._submit(A) for A in blocks]

    def __call__(self, A: np.ndarray) -> np.ndarray:
        """Images (B, d) of commands (B, T, n_joints), the rows split evenly across the workers."""
        parts = [p for p in np.array_split(A, len(self._conns)) if p.shape[0]]
        return np.concatenate([wait() for wait in self.submit(parts)]) if parts else np.empty((0, self.d))


def _pack(images: np.ndarray) -> np.ndarray:
    """Images as uint8 when every value is 0 or 1 (exactly recoverable), else as they are."""
    small = images.astype(np.uint8)
    return small if np.array_equal(small, images) else images


def _serve_chain(conn, cfg: RunConfig, canvas: CanvasConfig) -> None:
    """A chaining worker: repeats the planner's snapshot, restore, release, reset and run on its own world,
    and runs the trials it is sent; replies (task id, images) or (None, traceback text)."""
    snaps: dict[int, Any] = {}
    commands = [np.empty((0, 0, 0))]

    def build() -> EnvWorld:
        world = EnvWorld(chain_env(cfg, canvas))
        world.env.run(np.zeros((2, world.env.n_joints)))  # compile (or load) the kernels now
        world.env.reset()
        conn.send((0, np.zeros((1, 1), dtype=np.uint8)))  # ready
        return world

    def handle(world: EnvWorld, msg: tuple) -> None:
        op = msg[0]
        if op == "trials":
            _, tid, sid, lo, hi = msg
            out = np.empty((hi - lo, world.env.canvas.config.size ** 2))
            for b in range(lo, hi):
                world.restore(snaps[sid])
                out[b - lo] = world.run(commands[0][b])
            conn.send((tid, _pack(out)))
        elif op == "run":
            conn.send((msg[1], _pack(world.run(msg[2])[None])))
        elif op == "commands":
            commands[0] = msg[1]
        elif op == "snapshot":
            snaps[msg[1]] = world.snapshot()
        elif op == "restore":
            world.restore(snaps[msg[1]])
        elif op == "release":
            world.release(snaps.pop(msg[1]))
        elif op == "reset":
            world.env.reset()

    _loop(conn, build, handle)


class ChainPool(_Workers):
    """A :class:`controllers.chaining.ChainWorld` over ``env`` whose candidate trials run in ``workers``
    processes, each with its own world built as ``chain_env(cfg, canvas)`` (which must be how ``env`` was
    built: the executed runs check it, bit for bit).

    ``snapshot``, ``restore``, ``release`` and ``run`` act on ``env`` and are repeated in every worker, so all
    hold the same state; :meth:`trials` splits one step's candidates into chunks dealt to the workers in turn
    and yields their images in row order, as they arrive.  :meth:`reset` resets ``env`` and the workers (a
    chain starts from it); :meth:`close` stops the workers and leaves ``env`` open."""

    _kind = "chaining"

    def __init__(self, env, cfg: RunConfig, canvas: CanvasConfig, workers: int) -> None:
        self.local = EnvWorld(env)
        self._commands: np.ndarray | None = None  # the rows the workers hold
        super().__init__(_serve_chain, (cfg, canvas), workers)
        try:
            for w in range(workers):  # each world is built before the chain's clock starts
                self._wait(w, 0)
        except BaseException:
            self.close()
            raise

    def _id(self) -> int:
        self._next += 1
        return self._next

    def _all(self, msg: tuple) -> None:
        for w in range(len(self._conns)):
            self._send(w, msg)

    def reset(self) -> None:
        self.local.env.reset()
        self._all(("reset",))

    def snapshot(self) -> tuple[int, Any]:
        sid = self._id()
        snap = self.local.snapshot()
        self._all(("snapshot", sid))
        return sid, snap

    def restore(self, snap: tuple[int, Any]) -> None:
        self.local.restore(snap[1])
        self._all(("restore", snap[0]))

    def release(self, snap: tuple[int, Any]) -> None:
        self.local.release(snap[1])
        self._all(("release", snap[0]))

    def run(self, commands: np.ndarray) -> np.ndarray:
        """Execute ``commands`` here and in every worker; the image here, after checking the workers' are it."""
        c = np.ascontiguousarray(commands, dtype=np.float64)
        tids = [self._id() for _ in self._conns]
        for w, tid in enumerate(tids):
            self._send(w, ("run", tid, c))
        image = self.local.run(c)
        for w, tid in enumerate(tids):
            if not np.array_equal(self._wait(w, tid)[0], image):
                raise RuntimeError(f"chaining worker {w}'s world drew another image than the main process's; "
                                   "its world is not the one the chain runs in.")
        return image

    def trials(self, snap: tuple[int, Any], commands: np.ndarray) -> Iterator[np.ndarray]:
        """Images (d,) of every row of ``commands`` (n, T, n_joints) run from ``snap``, in row order."""
        A = np.asarray(commands, dtype=np.float64)
        if self._commands is None or self._commands.shape != A.shape or not np.array_equal(self._commands, A):
            self._commands = np.array(A, copy=True)
            self._all(("commands", self._commands))
        n, W = A.shape[0], len(self._conns)
        size = max(1, -(-n // (4 * W)))  # about four chunks per worker, so that scoring overlaps the physics
        pending = []
        for j, lo in enumerate(range(0, n, size)):
            w, tid = j % W, self._id()
            self._send(w, ("trials", tid, snap[0], lo, min(n, lo + size)))
            pending.append((w, tid))
        try:
            while pending:
                w, tid = pending[0]
                images = self._wait(w, tid)
                pending.pop(0)
                yield from images
        finally:
            for w, tid in pending:  # the consumer stopped early: collect the rest, so the pipes stay in step
                self._wait(w, tid)
