# UFACTORY xArm6 (pybullet_data's xarm/xarm6_robot.urdf) with the default hand part on its flange
# (link6). Needs pybullet (pip install 'bgr[pybullet]').
# Schema: docs/robot_yaml.md. Units: SI (rad, N m/rad, N m s/rad, N m, kg m^2).
name: xarm6-bgrhand
description:
  - file: python://pybullet_data/xarm/xarm6_robot.urdf
  - part: bgr_hand
    parent_link: link6
    rpy: [0.0, 0.0, 0.0]
mount: {pos: [0.0, 0.0, 0.0], rpy: [0.0, 0.0, 0.0]}
arm:
  base_link: link_base
  flange_link: link6
  joints: [joint1, joint2, joint3, joint4, joint5, joint6]
  home: [-0.3140, 0.4750, -1.4379, 1.2157, 2.0342, 0.8782]   # bgr robots home
  kp: [262, 1138, 251, 104, 47, 157]     # matches the default arm's palm compliance (bgr robots check)
  kd: [34.4, 75, 23.6, 8.0, 5.4, 8.0]      # bgr robots check: near-critical at home
  armature: 0.1
collision_exclude:
  - [link_base, link1]    # their hulls overlap at every posture (1.3 mm MuJoCo, 3.3 mm PyBullet at home)
