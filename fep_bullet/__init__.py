"""fep-bullet: motor primitives learned and chained by free-energy minimisation.

The world (this package): a URDF arm in headless pybullet, Pinocchio forward kinematics, and a canvas.
The agent lives in the sibling package ``controllers``.
"""

from .arm import DEFAULT_POSTURE, Arm, default_urdf
from .canvas import Canvas, CanvasConfig, rasterize
from .env import DrawingEnv, EnvConfig, Rollout
from .sim import SimConfig, Simulation

__version__ = "0.1.0"

__all__ = ["Arm", "DEFAULT_POSTURE", "default_urdf", "Canvas", "CanvasConfig", "rasterize",
           "DrawingEnv", "EnvConfig", "Rollout", "SimConfig", "Simulation", "__version__"]
