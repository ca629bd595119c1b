"""URDF files shipped with fep-bullet (installed as the ``fep_bullet.urdf`` package)."""
