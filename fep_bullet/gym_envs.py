"""Gymnasium environments: the drawing arm (``fep_bullet/Draw-v0``) and chaining primitives (``fep_bullet/Chain-v0``).

Importing this module (``gym`` extra) registers both ids, so ``gymnasium.make("fep_bullet.gym_envs:fep_bullet/Chain-v0",
letter="c")`` works without a separate import.

Canvas observations are (size, size, 1) uint8, 255 where inked.  With an EFE scorer ``score(image) ->
(G, q)`` (:meth:`fep_bullet.classifier.LetterClassifier.scorer`) a step's reward is the drop ``r_m =
G(o_{m-1}) - G(o_m)`` (``o_0`` blank): maximising the return ``G(blank) - G(final drawing)`` is
minimising the planners' objective (:mod:`controllers.planning`).  The worlds are deterministic:
``reset(seed=...)`` seeds ``self.np_random`` and nothing draws from a global generator.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from controllers.chaining import risk
from controllers.planning import Planner
from controllers.repertoire import Repertoire
from controllers.reservoir import Reservoir

from .classifier import DEFAULT_LETTERS, LetterClassifier
from .config import RunConfig, to_toml
from .errors import ConfigError, InputError, is_count
from .letters import load
from .world import (EnvWorld, chain_canvas, chain_env, letter_size, load_repertoire, make_arm, make_env,
                    repertoire_config)

__all__ = ["ChainEnv", "DrawEnv", "ENV_IDS", "random_repertoire", "register_envs"]

#: The registered ids and their classes.
ENV_IDS = {"fep_bullet/Draw-v0": "DrawEnv", "fep_bullet/Chain-v0": "ChainEnv"}


def _canvas_space(size: int) -> spaces.Box:
    return spaces.Box(0, 255, (size, size, 1), np.uint8)


def _canvas_obs(image: np.ndarray) -> np.ndarray:
    return (np.asarray(image) > 0.5).astype(np.uint8)[..., None] * np.uint8(255)


def _rgb(image: np.ndarray, tint: np.ndarray | None = None) -> np.ndarray:
    """White paper, black ink, and an optional map in [0, 1] tinted red, as (size, size, 3) uint8."""
    rgb = np.full(image.shape + (3,), 255.0)
    if tint is not None:
        rgb[..., 1:] -= 200.0 * tint[..., None]
    rgb[np.asarray(image) > 0.5] = 0.0
    return rgb.astype(np.uint8)


def _check_arguments(render_mode: str | None, name: str, count: int) -> None:
    if render_mode not in (None, "rgb_array"):
        raise ConfigError(f"render_mode must be 'rgb_array' or None, got {render_mode!r}.")
    if not is_count(count):
        raise ConfigError(f"{name} must be an integer >= 1, got {count!r}.")


def random_repertoire(n: int, rng: np.random.Generator, config: RunConfig | None = None) -> Repertoire:
    """n primitives with ``x_k ~ N(0, 1)`` on the reservoir and arm of ``config`` (default: the defaults).

    The reservoir's weights come from ``config.reservoir.seed``; ``rng`` draws only the ``x_k``, shape
    (n, n_units).  The filters are blank (a random repertoire has learned none).
    """
    config = config or RunConfig()
    reservoir = Reservoir(config.reservoir, make_arm(config).n_joints)
    x = rng.normal(0.0, 1.0, size=(int(n), reservoir.n_units))
    return Repertoire(x, reservoir, np.zeros((int(n), config.canvas.size ** 2)), to_toml(config))


class DrawEnv(gym.Env):
    """An arm drawing on a canvas: an action is joint velocities in [-1, 1]^n_joints for one control period
    (clipped; 1 is the arm's maximum joint speed, as in :meth:`fep_bullet.env.DrawingEnv.run`), an
    observation a Dict of ``joints`` (rad, (n_joints,)) and ``pen`` (canvas metres, (2,)).

    The world is the one ``fep-bullet learn`` builds (:func:`fep_bullet.world.make_env`): ``config``, a
    :class:`fep_bullet.config.RunConfig` (default: the defaults), with ``urdf`` and ``pen_frame`` in place of its
    arm's when given, so the joint speed, canvas and start posture are derived from the arm as a run derives
    them.  ``canvas_image`` adds the ``canvas`` to the observation; an episode is truncated after
    ``max_steps`` control steps (500: 5 s); with ``score(flat image) -> (G, q)`` the reward is the drop in
    ``G`` (else 0); ``render_mode`` ``"rgb_array"`` makes ``render()`` return the canvas as RGB,
    (size, size, 3) uint8.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 100}

    def __init__(self, urdf: str | Path | None = None, pen_frame: str | None = None,
                 config: RunConfig | None = None, canvas_image: bool = False, max_steps: int = 500,
                 score=None, render_mode: str | None = None) -> None:
        _check_arguments(render_mode, "max_steps", max_steps)
        config = config or RunConfig()
        if urdf is not None:
            config = config.replace(arm={"urdf": str(urdf), "pen_frame": pen_frame or ""})
        elif pen_frame is not None:
            config = config.replace(arm={"pen_frame": pen_frame})
        self.world = make_env(config)
        self.render_mode, self.max_steps, self.score = render_mode, max_steps, score
        self.canvas_image = bool(canvas_image)
        self.metadata = {**self.metadata, "render_fps": round(1.0 / self.world.config.sim.control_period)}
        n = self.world.n_joints
        self.action_space = spaces.Box(-1.0, 1.0, (n,), np.float32)
        obs = {"joints": spaces.Box(-np.inf, np.inf, (n,), np.float64),
               "pen": spaces.Box(-np.inf, np.inf, (2,), np.float64)}
        if self.canvas_image:
            obs["canvas"] = _canvas_space(self.world.canvas.config.size)
        self.observation_space = spaces.Dict(obs)
        self._t, self._g = 0, 0.0

    def _obs(self, joints: np.ndarray, pen: np.ndarray) -> dict[str, np.ndarray]:
        obs = {"joints": np.array(joints, dtype=np.float64), "pen": np.array(pen, dtype=np.float64)}
        if self.canvas_image:
            obs["canvas"] = _canvas_obs(self.world.canvas.image)
        return obs

    def _efe(self) -> dict[str, Any]:
        if self.score is None:
            return {}
        g, q = self.score(self.world.canvas.image.reshape(-1))
        return {"efe": float(g), "q": np.asarray(q, dtype=np.float64)}

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self.world.reset()
        self._t = 0
        info = self._efe()
        self._g = info.get("efe", 0.0)
        return self._obs(self.world.sim.joint_positions(), np.zeros(2)), info

    def step(self, action):
        v = np.clip(np.asarray(action, dtype=np.float64).reshape(1, -1), -1.0, 1.0)
        r = self.world.run(v)
        self._t += 1
        info = self._efe()
        g = info.get("efe", 0.0)
        reward, self._g = self._g - g, g
        return (self._obs(r.joint_angles[-1], r.pen_path[-1]), float(reward), False, self._t >= self.max_steps,
                info)

    def render(self):
        return _rgb(self.world.canvas.image) if self.render_mode == "rgb_array" else None

    def close(self) -> None:
        self.world.close()


class ChainEnv(gym.Env):
    """Chaining primitives towards a letter: action k (Discrete(n)) runs primitive k from the arm's current
    state, and the observation is the canvas.

    ``repertoire``: a :class:`Repertoire`, a ``repertoire.npz`` or its run folder, or None for a
    :func:`random_repertoire` of ``n`` primitives from ``default_rng(repertoire_seed)``.  ``letter``:
    the target.  ``classifier``: a :class:`LetterClassifier` or its file, or None to fit one on
    ``letters`` from ``data`` as ``fep-bullet chain --classes paper`` does, on the repertoire's own canvas with
    its letter size (:func:`fep_bullet.world.chain_canvas`, :func:`fep_bullet.world.letter_size`; the chain command's
    default model is :func:`fep_bullet.experiments.drawing.none_classifier`'s).  ``steps``: M,
    primitives per episode; ``ambiguity``: one of :data:`fep_bullet.classifier.AMBIGUITIES`; ``T``:
    control steps per primitive (default: the repertoire's ``search.steps``).  ``render()`` in
    ``"rgb_array"`` mode tints the target's filter red under the canvas.

    Each step's ``info`` holds ``efe`` (``G`` of the canvas, nats), ``q`` (posterior, (m,)),
    ``complexity`` (``KL(q || p)``, nats) and ``hit`` (the argmax of ``q`` is the target).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 2}

    def __init__(self, repertoire: Repertoire | str | Path | None = None, letter: str = "c",
                 classifier: LetterClassifier | str | Path | None = None, steps: int = 5,
                 ambiguity: str = "tempered", T: int | None = None, n: int = 10, repertoire_seed: int = 0,
                 letters: tuple[str, ...] = DEFAULT_LETTERS, data: str | Path | None = None,
                 render_mode: str | None = None) -> None:
        _check_arguments(render_mode, "steps", steps)
        if repertoire is None:
            repertoire = random_repertoire(n, np.random.default_rng(repertoire_seed))
        elif not isinstance(repertoire, Repertoire):
            repertoire = load_repertoire(repertoire)
        cfg = repertoire_config(repertoire)
        if classifier is None:
            canvas = chain_canvas(cfg)
            classifier = LetterClassifier.fit(load(data), letters, canvas, letter_size(canvas))
        elif not isinstance(classifier, LetterClassifier):
            classifier = LetterClassifier.load(classifier)
        self.repertoire, self.classifier, self.letter, self.steps = repertoire, classifier, letter, steps
        self.scorer = classifier.scorer(letter, ambiguity)
        self.target = classifier.index(letter)
        self.T = cfg.search.steps if T is None else T
        self.world = chain_env(cfg, classifier.canvas)
        self.commands = repertoire.commands(int(self.T))
        if self.commands.shape[2] != self.world.n_joints:
            self.world.close()
            raise InputError(f"the repertoire's reservoir has {self.commands.shape[2]} outputs but the arm has "
                             f"{self.world.n_joints} joints.")
        self.render_mode = render_mode
        self.action_space = spaces.Discrete(repertoire.n)
        self.observation_space = _canvas_space(classifier.canvas.size)
        self._m, self._g = 0, math.nan

    def _info(self) -> dict[str, Any]:
        g, q = self.scorer(self.world.canvas.image.reshape(-1))
        return {"efe": float(g), "q": q, "complexity": float(risk(q, self.scorer.log_pref)),
                "hit": bool(int(np.argmax(q)) == self.target), "step": self._m}

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self.world.reset()
        self._m = 0
        info = self._info()
        self._g = info["efe"]
        return _canvas_obs(self.world.canvas.image), info

    def step(self, action):
        k = int(action)
        if not self.action_space.contains(k):
            raise InputError(f"action {action!r} is not a primitive index in [0, {self.action_space.n}).")
        self.world.run(self.commands[k])
        self._m += 1
        info = self._info()
        reward, self._g = self._g - info["efe"], info["efe"]
        return _canvas_obs(self.world.canvas.image), float(reward), self._m >= self.steps, False, info

    def plan(self, plan: Planner) -> list[int]:
        """The primitives a planner (:func:`controllers.planning.planner`) chooses for the rest of the episode.

        The planner runs and rewinds the env's own world from its current state; the world is then
        put back, so stepping the returned actions draws what the planner saw.
        """
        if self._m >= self.steps:
            raise InputError("the episode is over: reset the env before planning again.")
        snap = self.world.snapshot()
        try:
            result = plan(EnvWorld(self.world), self.commands, self.scorer, self.steps - self._m,
                          log_pref=self.scorer.log_pref)
            self.world.restore(snap)
        finally:
            self.world.release(snap)
        return [int(k) for k in result.ks]

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        c = self.classifier
        f = c.means[self.target].reshape(c.canvas.size, c.canvas.size)
        return _rgb(self.world.canvas.image, f / max(float(f.max()), 1e-12))

    def close(self) -> None:
        self.world.close()


def register_envs() -> None:
    """Register :data:`ENV_IDS` with Gymnasium (again harmless)."""
    for env_id, cls in ENV_IDS.items():
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point=f"{__name__}:{cls}")


register_envs()
