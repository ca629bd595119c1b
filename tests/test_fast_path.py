"""The tuned rollout path gives exactly the results of a straightforward one."""

from __future__ import annotations

import numpy as np
import pytest
import pybullet as p

from fep_bullet import DrawingEnv, rasterize


def simple_rollout(env: DrawingEnv, commands: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Reference: one pybullet call at a time, every joint guarded at every step, FK point by point."""
    sim, arm = env.sim, env.arm
    cid, body = sim.client_id, sim.body_id
    idx = [sim._idx[i] for i in range(arm.n_joints)]
    dt = sim.config.control_period
    q = [p.getJointState(body, j, physicsClientId=cid)[0] for j in idx]
    angles = []
    for a in commands * env.speed:
        cmd = list(a)
        for i in range(arm.n_joints):
            hi = (arm.upper[i] - q[i]) / dt
            lo = (arm.lower[i] - q[i]) / dt
            if cmd[i] > hi:
                cmd[i] = max(hi, 0.0)
            elif cmd[i] < lo:
                cmd[i] = min(lo, 0.0)
        p.setJointMotorControlArray(body, idx, p.VELOCITY_CONTROL, targetVelocities=cmd,
                                    forces=sim._forces, physicsClientId=cid)
        for _ in range(sim.config.substeps):
            p.stepSimulation(physicsClientId=cid)
        q = [p.getJointState(body, j, physicsClientId=cid)[0] for j in idx]
        angles.append(q)
    angles = np.array(angles)
    path = [np.zeros(2)] + [arm.project(arm.pen_position(qq)) for qq in angles]
    return rasterize(np.array(path), env.canvas.config), angles


def test_fast_rollout_equals_simple_rollout_bit_for_bit():
    env = DrawingEnv.from_urdf()
    try:
        rng = np.random.default_rng(0)
        cases = [np.tanh(np.cumsum(rng.normal(0, 0.3, size=(100, 2)), axis=0)) for _ in range(4)]
        cases.append(np.tile([0.2, 1.0], (100, 1)))  # drives the elbow into its limit: the guarded branch
        for cmds in cases:
            env.reset()
            fast = env.run(cmds)
            env.reset()
            img, angles = simple_rollout(env, cmds)
            np.testing.assert_array_equal(fast.joint_angles, angles)
            np.testing.assert_array_equal(fast.image, img)
        assert fast.joint_angles[:, 1].max() <= env.arm.upper[1] + 1e-5  # stopped at the limit
    finally:
        env.close()


# ------------------------------------------------------------------ learner
def plain_learning(reservoir, observe, d, search, kohonen_cfg, fe, rng):
    """Reference learner: algorithm 1 one iteration at a time, the likelihood row scored afresh."""
    from controllers import schedules
    from controllers.free_energy import bernoulli_terms, inaccuracy, log_ring_prior
    from controllers.kohonen import KohonenRing

    n, P = search.primitives, search.pairs
    x = rng.normal(0.0, search.x_init_std, size=(n, reservoir.n_units))
    ring = KohonenRing.random(n, d, rng, low=kohonen_cfg.init_low, high=kohonen_cfg.init_high)
    priors = [log_ring_prior(k, n, fe.beta, fe.cyclic) for k in range(n)]
    scale, hist = 0.0, []
    for e in range(search.iterations):
        frac = e / search.iterations
        sigma = search.sigma(frac)
        width = kohonen_cfg.width(frac, n)
        lr_k = kohonen_cfg.rate(frac)
        k = int(rng.integers(n))
        delta = rng.normal(0.0, sigma, size=(P, reservoir.n_units))
        O = observe(reservoir.run(np.concatenate([x[k] + delta, x[k] - delta]), search.steps))
        comp, inacc, iws = [], [], []
        for o in O:
            iw = ring.winner(o)
            if search.update_order == "interleaved":
                target = iw if fe.inaccuracy == "winner" else k
                comp.append(-priors[k][iw])
                inacc.append(inaccuracy(o, *bernoulli_terms(ring.filters[target], fe.eps)))
            iws.append(iw)
            if lr_k > 0.0:
                ring.update(o, iw, width * width, lr_k)
        if search.update_order == "paper":  # both maps updated, then both scores (algorithm 1 as printed)
            for o, iw in zip(O, iws):
                target = iw if fe.inaccuracy == "winner" else k
                comp.append(-priors[k][iw])
                inacc.append(inaccuracy(o, *bernoulli_terms(ring.filters[target], fe.eps)))
        f = np.array(comp) + np.array(inacc)
        mean_abs = float(np.mean(np.abs(f[:P] - f[P:])))
        scale = mean_abs if scale <= 0.0 else scale + search.scale_rate * (mean_abs - scale)
        along = sigma if search.step_scaling == "unit" else search.sigma_high
        x[k] = schedules.antithetic_step(x[k], delta, f[:P], f[P:], along, scale, lr=search.step_size)
        hist.append((k, iws, np.mean(comp), np.mean(inacc)))
    return x, ring.filters.copy(), hist


@pytest.mark.parametrize("pairs, inaccuracy, order, scaling", [(1, "goal", "interleaved", "unit"),
                                                              (2, "winner", "interleaved", "probe"),
                                                              (1, "goal", "paper", "unit")])
def test_learner_with_lookahead_equals_the_plain_loop_bit_for_bit(pairs, inaccuracy, order, scaling):
    """Look-ahead reservoir batches and cached likelihood rows change no bit of a run."""
    from controllers.random_search import FreeEnergyConfig, KohonenConfig, Learner, SearchConfig
    from controllers.reservoir import Reservoir, ReservoirConfig
    from fep_bullet.experiments.world import PrimitiveWorld

    env = DrawingEnv.from_urdf()
    try:
        world = PrimitiveWorld(env)
        reservoir = Reservoir(ReservoirConfig(seed=4), env.n_joints)
        # Few primitives, so that repeated k within a look-ahead batch happen often.
        search = SearchConfig(primitives=6, iterations=120, pairs=pairs, update_order=order, step_scaling=scaling)
        kc, fe = KohonenConfig(), FreeEnergyConfig(inaccuracy=inaccuracy)
        x_ref, W_ref, hist = plain_learning(reservoir, world.observe, world.d, search, kc, fe,
                                            np.random.default_rng(11))
        learner = Learner.create(reservoir, world.observe, world.d, search, kc, fe, np.random.default_rng(11))
        batches = []
        fill = learner._fill
        learner._fill = lambda: (fill(), batches.append(len(learner._ready)))
        learner.run()
    finally:
        env.close()
    assert max(batches) > 1 and min(batches) >= 1  # batches of several iterations did happen
    np.testing.assert_array_equal(learner.x, x_ref)
    np.testing.assert_array_equal(learner.kohonen.filters, W_ref)
    np.testing.assert_array_equal(learner.history.k, [h[0] for h in hist])
    np.testing.assert_array_equal(learner.history.winners, [h[1] for h in hist])
    np.testing.assert_array_equal(learner.history.complexity, [h[2] for h in hist])
    np.testing.assert_array_equal(learner.history.inaccuracy, [h[3] for h in hist])


def test_reservoir_rows_do_not_depend_on_the_batch_size():
    """What the look-ahead relies on: a row's commands are the same in any even batch up to its cap."""
    from controllers.random_search import LOOKAHEAD_ROWS
    from controllers.reservoir import Reservoir, ReservoirConfig

    reservoir = Reservoir(ReservoirConfig(seed=2), 2)
    X = np.random.default_rng(3).normal(size=(LOOKAHEAD_ROWS, reservoir.n_units))
    pairs = [reservoir.run(X[i:i + 2], 100) for i in range(0, LOOKAHEAD_ROWS, 2)]
    for B in range(2, LOOKAHEAD_ROWS + 1, 2):
        A = reservoir.run(X[:B], 100)
        for i in range(0, B, 2):
            np.testing.assert_array_equal(A[i:i + 2], pairs[i // 2])


def test_checkpoint_taken_inside_a_lookahead_batch_resumes_bit_for_bit():
    from controllers.random_search import FreeEnergyConfig, KohonenConfig, Learner, SearchConfig
    from controllers.reservoir import Reservoir, ReservoirConfig
    from fep_bullet.experiments.world import PrimitiveWorld

    env = DrawingEnv.from_urdf()
    try:
        world = PrimitiveWorld(env)
        reservoir = Reservoir(ReservoirConfig(seed=4), env.n_joints)
        search = SearchConfig(primitives=8, iterations=60)
        args = (reservoir, world.observe, world.d, search, KohonenConfig(), FreeEnergyConfig())
        whole = Learner.create(*args, np.random.default_rng(5))
        whole.run()
        first = Learner.create(*args, np.random.default_rng(5))
        first.run(until=23)
        assert first._queue  # draws for later iterations were made ahead of e = 23
        saved = first.state_arrays()
        second = Learner.create(*args, np.random.default_rng(99))
        second.load_state(saved)
        second.run()
    finally:
        env.close()
    np.testing.assert_array_equal(second.x, whole.x)
    np.testing.assert_array_equal(second.kohonen.filters, whole.kohonen.filters)
    np.testing.assert_array_equal(second.history.winners, whole.history.winners)


# ------------------------------------------------------------------ compiled kernels
def _with_numpy_kernels(fn):
    """Run ``fn`` with the numpy twins of the compiled kernels."""
    from controllers import kernels

    kernels._build()
    saved = kernels._compiled
    kernels._compiled = False
    try:
        return fn()
    finally:
        kernels._compiled = saved


def test_compiled_kernels_are_in_use_when_numba_is_installed():
    import importlib.util
    import os

    from controllers import kernels

    disabled = os.environ.get("FEP_BULLET_NO_NUMBA", "") not in ("", "0")
    installed = importlib.util.find_spec("numba") is not None
    assert kernels.backend() == ("numba" if installed and not disabled else "numpy")


def test_kohonen_kernel_equals_its_numpy_twin_bit_for_bit():
    from controllers.kohonen import KohonenRing

    rng = np.random.default_rng(8)
    for trial in range(20):
        W0 = rng.uniform(0.0, 1.0, size=(12, 300))
        o = (rng.random(300) < 0.1).astype(float) if trial % 2 else rng.random(300)
        i_w, width_sq, lr = int(rng.integers(12)), float(rng.uniform(0, 30)), float(rng.uniform(0, 1))
        fast, slow = KohonenRing(W0), KohonenRing(W0)
        rows_fast = fast.update(o, i_w, width_sq, lr)
        rows_slow = _with_numpy_kernels(lambda: slow.update(o, i_w, width_sq, lr))
        np.testing.assert_array_equal(rows_fast, rows_slow)
        np.testing.assert_array_equal(fast.filters, slow.filters)
        np.testing.assert_array_equal(fast.half_sq, slow.half_sq)
        assert not np.array_equal(fast.filters, W0)  # the update did something

