"""Linkage physics of the swingboard exercise bed: kinematics, dynamics, forces, stresses,
simulation, optimisation. No rclpy here; see docs/dynamics.md for the conventions."""

from .config import (ConfigError, LinkageConfig, PatientLoad, config_from_dict, config_to_dict,
                     default_config, load_config, save_config)
from .dynamics import LinkageDynamics, Plant, TorqueBreakdown
from .kinematics import Linkage, Pose, grashof_class
from .materials import MATERIALS, Material

__all__ = ['ConfigError', 'LinkageConfig', 'PatientLoad', 'config_from_dict', 'config_to_dict',
           'default_config', 'load_config', 'save_config', 'LinkageDynamics', 'Plant',
           'TorqueBreakdown', 'Linkage', 'Pose', 'grashof_class', 'MATERIALS', 'Material']
