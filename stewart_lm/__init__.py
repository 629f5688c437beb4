"""stewart_lm: a 6-DOF motion platform driven by six permanent-magnet linear motors (model, control, ROS 2)."""

from .kinematics import ForwardKinematicsError, UnreachablePoseError
from .params import ParameterError, PlatformParams
from .platform import Platform
from .simulation import SimulationError, SimulationResult

__all__ = ["Platform", "PlatformParams", "ParameterError", "UnreachablePoseError", "ForwardKinematicsError",
           "SimulationError", "SimulationResult"]
