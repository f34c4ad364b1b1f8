# Franka Emika Panda (pybullet_data's franka_panda/panda.urdf, its gripper dropped) with the default
# hand part on its flange, turned -45 deg about the flange z axis so the wrist housing stays above
# the palm face (docs/porting.md). Needs pybullet (pip install 'bgr[pybullet]').
# Schema: docs/robot_yaml.md. Units: SI (rad, N m/rad, N m s/rad, N m, kg m^2).
name: panda-bgrhand
description:
  - file: python://pybullet_data/franka_panda/panda.urdf
    drop: [panda_hand]
  - part: bgr_hand
    parent_link: panda_link8
    rpy: [0.0, 0.0, -0.785]
mount: {pos: [0.0, 0.0, 0.0], rpy: [0.0, 0.0, 0.0]}
arm:
  base_link: panda_link0
  flange_link: panda_link8
  joints: [panda_joint1, panda_joint2, panda_joint3, panda_joint4, panda_joint5, panda_joint6, panda_joint7]
  home: [-0.0897, 0.3591, -0.2603, -2.0190, 1.1705, 1.1084, 1.4363]   # bgr robots home
  kp: [600, 600, 400, 400, 150, 150, 100]
  kd: [74, 77, 52, 45, 18, 17, 11]              # bgr robots check: near-critical at home
  armature: 0.1
collision_exclude:
  - [panda_link0, panda_link1]    # PyBullet: their hulls overlap by 1 mm at every posture
