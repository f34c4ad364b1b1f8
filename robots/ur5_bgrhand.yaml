# Universal Robots UR5 (example-robot-data's ur_description/urdf/ur5_robot.urdf) with the default
# hand part on its tool flange (tool0). Needs the data package: pip install 'bgr[robots]'
# (example-robot-data, installed as data only, hence python://DISTRIBUTION/path from site-packages).
# Schema: docs/robot_yaml.md. Units: SI (rad, N m/rad, N m s/rad, N m, kg m^2).
name: ur5-bgrhand
description:
  - file: python://example-robot-data/cmeel.prefix/share/example-robot-data/robots/ur_description/urdf/ur5_robot.urdf
  - part: bgr_hand
    parent_link: tool0
    rpy: [0.0, 0.0, 0.0]
mount: {pos: [0.0, 0.0, 0.0], rpy: [0.0, 0.0, 0.0]}
arm:
  base_link: base_link
  flange_link: tool0
  joints: [shoulder_pan_joint, shoulder_lift_joint, elbow_joint, wrist_1_joint, wrist_2_joint, wrist_3_joint]
  home: [-0.4343, -1.2093, 1.4070, -0.1977, -0.6961, -1.5709]   # bgr robots home
  # kp matching the default arm's palm compliance (bgr robots check): at [600, 600, 400, 150, 150, 100] the palm
  # was half as compliant, stayed put where the default's slides toward the object, and grasped 87.5 %
  # (200 episodes; at these kp 95.0 %, docs/results.md).
  kp: [275, 600, 200, 60, 75, 100]
  kd: [49.5, 86.5, 28.8, 9.5, 10.6, 6.9]    # bgr robots check: near-critical at home
  armature: 0.1
