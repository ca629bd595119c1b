"""The agent: reservoir, Kohonen ring, free energy, random search, chaining.

Its core (every module but ``baselines``) uses numpy only, with numba, when installed, compiling the Kohonen
move (``controllers/kernels.py``).  ``controllers/baselines.py``, the other makes of repertoire that the
paper's method is compared with, also uses scipy (a dependency of fep-bullet) and, for MAP-Elites, pyribs
(the ``baselines`` extra, imported when MAP-Elites runs).  The package never imports pybullet or
``fep_bullet``: the world reaches it through plain arrays and callables.
"""
