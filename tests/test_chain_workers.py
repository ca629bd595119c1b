"""Chaining across worker processes (ChainPool): the same chain, bit for bit, as in one process."""

from __future__ import annotations

import math

import numpy as np
import pytest

from controllers.chaining import ChainResult, greedy_chain, trial_images
from controllers.errors import ParameterError
from controllers.planning import beam_chain, planner
from fep_bullet.classifier import CHAIN_CANVAS
from fep_bullet.config import RunConfig
from fep_bullet.errors import ConfigError
from fep_bullet.experiments.chain import EnvWorld, chain_env, run_chain
from fep_bullet.experiments.pool import ChainPool

from helpers import assert_user_error, run_main


def _same(a: ChainResult, b: ChainResult) -> None:
    for name in ("ks", "efe", "q_steps", "q", "images", "rewind_exact", "risk_steps"):
        np.testing.assert_array_equal(getattr(b, name), getattr(a, name), err_msg=name)
    assert a.risk == b.risk


@pytest.mark.parametrize("name, width", [("greedy", None), pytest.param("beam", 3, marks=pytest.mark.slow)])
def test_two_workers_give_the_one_process_chain(name, width, small_chain):
    cfg, rep, clf = small_chain(n=7, seed=3, letters=("a", "b", "c"))
    env = chain_env(cfg, CHAIN_CANVAS)
    try:
        one, A = run_chain(rep, "b", clf, env, steps=4, plan=planner(name, width))
        two, A2 = run_chain(rep, "b", clf, env, steps=4, plan=planner(name, width), workers=2)
        np.testing.assert_array_equal(A, A2)
        _same(one, two)
        assert len(set(one.ks.tolist())) > 1  # the candidates' states differ from step to step
        # The main process's world ends after the chosen sequence, as in one process.
        np.testing.assert_array_equal(env.canvas.image.reshape(-1), two.images[-1])
    finally:
        env.close()


def test_pool_trials_are_the_restore_and_run_images_in_order(small_chain):
    cfg, rep, clf = small_chain(n=5, seed=3, letters=("a", "b", "c"))
    A = rep.commands(cfg.search.steps)
    env, ref = chain_env(cfg, CHAIN_CANVAS), chain_env(cfg, CHAIN_CANVAS)
    try:
        with ChainPool(env, cfg, CHAIN_CANVAS, 2) as pool:
            pool.reset()
            ref.reset()
            world = EnvWorld(ref)
            for k in (3, 0):  # a prefix, executed in both
                pool.run(A[k])
                world.run(A[k])
            snap, snap_ref = pool.snapshot(), world.snapshot()
            got = np.stack(list(trial_images(pool, snap, A)))
            want = np.stack([image.copy() for image in trial_images(world, snap_ref, A)])
            np.testing.assert_array_equal(got, want)
            assert got.dtype == want.dtype == np.float64
            assert not all(np.array_equal(got[0], g) for g in got[1:])
            # A consumer that stops early (a NaN score) leaves the pool in step for the next call.
            with pytest.raises(ParameterError, match="NaN for candidate 0 at step 0"):
                greedy_chain(pool, A, lambda image: (math.nan, np.ones(2) / 2), steps=1)
            pool.restore(snap)
            np.testing.assert_array_equal(np.stack(list(pool.trials(snap, A))), want)
            pool.release(snap)
            world.release(snap_ref)
    finally:
        env.close()
        ref.close()


def test_a_worker_in_another_world_is_refused(small_chain):
    cfg, rep, clf = small_chain(n=3, seed=3, letters=("a", "b", "c"))
    A = rep.commands(cfg.search.steps)
    env = chain_env(cfg, CHAIN_CANVAS)
    other = cfg.replace(arm={"max_joint_speed": 0.6})  # the workers' arm moves at half the speed
    try:
        with ChainPool(env, other, CHAIN_CANVAS, 2) as pool:
            pool.reset()
            with pytest.raises(RuntimeError, match="chaining worker 0's world drew another image"):
                pool.run(A[0])
    finally:
        env.close()


def test_run_chain_refuses_a_bad_worker_count(small_chain):
    cfg, rep, clf = small_chain(n=3, seed=3, letters=("a", "b", "c"))
    env = chain_env(cfg, CHAIN_CANVAS)
    try:
        with pytest.raises(ConfigError, match="workers must be an integer >= 1, got 0"):
            run_chain(rep, "a", clf, env, steps=1, workers=0)
    finally:
        env.close()


@pytest.mark.slow  # three worker processes; the default tier runs greedy through a pool of two
def test_beam_through_the_pool_matches_beam_in_one_world(small_chain):
    cfg, rep, clf = small_chain(n=4, seed=5, letters=("a", "b", "c"))
    A = rep.commands(cfg.search.steps)
    score = clf.scorer("c")
    env = chain_env(cfg, CHAIN_CANVAS)
    try:
        env.reset()
        one = beam_chain(EnvWorld(env), A, score, steps=3, width=2, log_pref=score.log_pref)
        with ChainPool(env, cfg, CHAIN_CANVAS, 3) as pool:  # more workers than some chunks
            pool.reset()
            _same(one, beam_chain(pool, A, score, steps=3, width=2, log_pref=score.log_pref))
    finally:
        env.close()


def test_the_chaining_time_line_is_the_wall_time_over_the_floor_share():
    from fep_bullet.experiments.evaluate import chaining_time_line

    line = chaining_time_line({"wall_seconds": 2.0, "rollouts": 100, "workers": 2}, 0.01)
    # 100 rollouts x 10 ms / 2 workers = 0.5 s of floor; 2 s of wall is 4 times that.
    assert line == ("chaining: 2.0 s wall for 100 rollouts on 2 worker(s) = 4.00 x (rollouts x floor rollout "
                    "10.000 ms / workers)")


def test_evaluate_chaining_counts_the_rollouts_it_ran(tmp_path, letters_file):
    from controllers.planning import beam_rollouts
    from fep_bullet.experiments.evaluate import ChainStudy, evaluate_chaining

    base = RunConfig().replace(search={"iterations": 20, "steps": 30})
    study = ChainStudy(sizes=(3,), repertoires=1, letters=("c", "s"), model="classes", classes="paper", steps=2)
    rep = evaluate_chaining(base, study, tmp_path, data=str(letters_file))
    timing = rep["chaining_time"]
    # learned and random, two letters each, M = 2 greedy steps over n = 3: (3 + 1) runs per step.
    assert timing["rollouts"] == 2 * 2 * 2 * (3 + 1) == 4 * beam_rollouts(3, 2, 1)
    assert timing["workers"] == 1 and timing["wall_seconds"] > 0
    assert "chaining_time" not in (tmp_path / "chaining.json").read_text()  # a timing: printed, not written


def test_chain_refuses_a_bad_worker_count_with_exit_2(tmp_path, capsys):
    result = run_main(capsys, "chain", "--repertoire", str(tmp_path / "none.npz"), "--letter", "s",
                      "--out", str(tmp_path / "out"), "--workers", "0")
    assert_user_error(result, "--workers must be an integer >= 1, got 0.")
