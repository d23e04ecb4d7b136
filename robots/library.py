"""The built-in robots from URDF (example-robot-data), by name.

* ``z1-rail``: Unitree's Z1 arm (6 revolute joints, gripper locked) on a prismatic rail
  along world x: the paper's moving base + arm with a market 6-DOF arm. The tool point
  is 0.12 m ahead of the gripper stator, between the jaws. Task: 3-D tool position.
* ``b1z1``: Unitree's B1 quadruped with the Z1 on its back, free-flyer trunk, the four
  feet ``FL_foot``, ``FR_foot``, ``RL_foot``, ``RR_foot`` as point contacts, the SRDF's
  ``standing_with_arm_up`` settled onto flat ground. Task: 3-D tool position.
* ``panda``: Franka's Panda, 7 revolute joints on a fixed base (fingers locked), in the
  SRDF's ``default`` pose; the tool point is ``panda_hand_tcp``. A redundant arm: 7 joints
  for the 3-D tool position, its null space held by every allocator
  (:mod:`wbc.null_space`, or ``qp_wbc``'s posture task).
* ``anymal-kinova``: ANYbotics' ANYmal B with a Kinova Gen2 6-joint arm (example-robot-data's
  ``anymal-kinova``), free-flyer trunk, the feet found by name (``LF_FOOT``, ``RF_FOOT``,
  ``LH_FOOT``, ``RH_FOOT``, ordered FL, FR, RL, RR), the SRDF's ``standing_with_arm_up``
  settled onto flat ground; the tool point is the arm's ``j2s6s200_end_effector``. A second
  legged manipulator, of another maker, joint layout and mass (about 36 kg).
* ``go2``: Unitree's Go2 quadruped, no arm (about 15 kg), free-flyer trunk, the feet
  found by name (``FL_foot``, ...), standing by inverse kinematics (no SRDF pose: each foot
  below its hip, :mod:`robots.standing`) settled onto flat ground. The tool point is the
  trunk's ``base`` frame: the tool task is the trunk's position, carried by the legs
  (:attr:`~robots.robot.Robot.tool_on_trunk`), and an object is a load on the trunk.
"""

from __future__ import annotations

from robots.urdf import UrdfRobotSpec

FEET = ("FL_foot", "FR_foot", "RL_foot", "RR_foot")

PRESETS: dict[str, UrdfRobotSpec] = {
    "z1-rail": UrdfRobotSpec(
        name="z1-rail", urdf="z1_description/urdf/z1.urdf", srdf="z1_description/srdf/z1.srdf",
        keyframe="arm_up", root_joint="prismatic_x", tool_frame="gripperStator",
        tool_offset=(0.12, 0.0, 0.0), locked_joints=("jointGripper",)),
    "b1z1": UrdfRobotSpec(
        name="b1z1", urdf="b1_description/urdf/b1-z1.urdf",
        srdf="b1_description/srdf/b1-z1.srdf", keyframe="standing_with_arm_up",
        root_joint="free_flyer", tool_frame="gripperStator", tool_offset=(0.12, 0.0, 0.0),
        contact_frames=FEET, locked_joints=("jointGripper",)),
    "panda": UrdfRobotSpec(
        name="panda", urdf="panda_description/urdf/panda.urdf",
        srdf="panda_description/srdf/panda.srdf", keyframe="default", root_joint="fixed",
        tool_frame="panda_hand_tcp",
        locked_joints=("panda_finger_joint1", "panda_finger_joint2")),
    "anymal-kinova": UrdfRobotSpec(
        name="anymal-kinova", urdf="anymal_b_simple_description/robots/anymal-kinova.urdf",
        srdf="anymal_b_simple_description/srdf/anymal-kinova.srdf",
        keyframe="standing_with_arm_up", root_joint="free_flyer",
        tool_frame="j2s6s200_end_effector", contact_frames=("auto",)),
    "go2": UrdfRobotSpec(
        name="go2", urdf="go2_description/urdf/go2.urdf", root_joint="free_flyer",
        tool_frame="base", contact_frames=("auto",)),
}
"""Built-in robot descriptions by name."""
