"""Policies on the Gymnasium chaining env: random actions against the EFE planners (greedy and beam).

Runs headless.  With a learned repertoire (``fep-bullet learn --preset quick --out runs/quick``):

    FEP_BULLET_DATA=path/to/character_trajectories \
        python examples/chain_env_policies.py --repertoire runs/quick --letter c

or, without one, on a random repertoire of ``--n`` primitives.  For each policy it prints the final
complexity KL(q || p) (nats), the hit, the return (G(blank) - G(final)) and the wall time; with
stable-baselines3 installed, it also trains PPO for ``--rl-steps`` env steps and scores it the same way.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from controllers.planning import planner
from fep_bullet.gym_envs import ChainEnv, random_repertoire


def episode(env: ChainEnv, actions, seed: int) -> dict:
    """Reset with ``seed``, step through ``actions`` (a list, or a callable obs -> action), summarise."""
    obs, info = env.reset(seed=seed)
    total, done, m = 0.0, False, 0
    while not done:
        k = actions(obs) if callable(actions) else actions[m]
        obs, reward, done, truncated, info = env.step(k)
        total, m = total + reward, m + 1
        done = done or truncated
    return {"complexity": info["complexity"], "hit": info["hit"], "return": total}


def show(name: str, rows: list[dict], seconds: float) -> None:
    c = np.array([r["complexity"] for r in rows])
    hits = sum(r["hit"] for r in rows)
    ret = np.mean([r["return"] for r in rows])
    print(f"{name:<22} complexity {c.mean():6.3f} nats  hit {hits}/{len(rows)}  return {ret:7.3f}  "
          f"{seconds:7.2f} s")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repertoire", default=None, help="repertoire.npz or its run folder (default: random)")
    parser.add_argument("--n", type=int, default=10, help="primitives of the random repertoire (default 10)")
    parser.add_argument("--letter", default="c")
    parser.add_argument("--steps", type=int, default=5, help="M, primitives per episode (default 5)")
    parser.add_argument("--width", type=int, default=3, help="beam width B (default 3)")
    parser.add_argument("--episodes", type=int, default=20, help="episodes of the random policy (default 20)")
    parser.add_argument("--rl-steps", type=int, default=3000, help="PPO training steps, if installed")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--data", default=None, help="Character Trajectories folder (default: $FEP_BULLET_DATA)")
    args = parser.parse_args()

    rep = args.repertoire or random_repertoire(args.n, np.random.default_rng(args.seed))
    with ChainEnv(repertoire=rep, letter=args.letter, steps=args.steps, data=args.data) as env:
        print(f"letter '{args.letter}', {env.action_space.n} primitives, M = {args.steps}, T = {env.T}")

        t = time.perf_counter()
        env.action_space.seed(args.seed)
        rows = [episode(env, [int(env.action_space.sample()) for _ in range(args.steps)], args.seed + e)
                for e in range(args.episodes)]
        show(f"random ({args.episodes} episodes)", rows, time.perf_counter() - t)

        for name, width in (("greedy", None), ("beam", args.width)):
            t = time.perf_counter()
            env.reset(seed=args.seed)
            ks = env.plan(planner(name, width))
            row = episode(env, ks, args.seed)
            show(f"{name}" + (f" (B = {width})" if width else ""), [row], time.perf_counter() - t)
            print(f"{'':<22} k = {ks}")

        try:
            from stable_baselines3 import PPO
        except ImportError:
            print("stable-baselines3 is not installed: no RL agent trained.")
            return
        t = time.perf_counter()
        model = PPO("CnnPolicy", env, n_steps=128, batch_size=64, seed=args.seed, verbose=0)
        model.learn(total_timesteps=args.rl_steps)
        row = episode(env, lambda obs: int(model.predict(obs, deterministic=True)[0]), args.seed)
        show(f"PPO ({args.rl_steps} steps)", [row], time.perf_counter() - t)


if __name__ == "__main__":
    main()
