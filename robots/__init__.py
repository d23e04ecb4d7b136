"""Robot models (Pinocchio) and simulated plants."""

from robots.planar_arm import PlanarArmParams, build_planar_arm_model, planar_arm
from robots.plant import Plant, PlantState
from robots.robot import Robot, TaskKinematics

__all__ = [
    "PlanarArmParams",
    "Plant",
    "PlantState",
    "Robot",
    "TaskKinematics",
    "build_planar_arm_model",
    "planar_arm",
]
