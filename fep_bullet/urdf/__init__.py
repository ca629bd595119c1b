"""URDF files shipped with fep-bullet (the top-level ``urdf/`` folder links here)."""
