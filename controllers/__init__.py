"""The agent: reservoir, Kohonen ring, free energy, random search, chaining.

This package uses numpy only.  It never imports pybullet or ``fep_bullet``:
the world reaches it through plain arrays and callables.
"""
