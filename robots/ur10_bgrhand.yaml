# Universal Robots UR10 (example-robot-data's ur_description/urdf/ur10_robot.urdf) with the default
# hand part on its tool flange (tool0). Needs the data package: pip install 'bgr[robots]'.
# Ported with YAML and `bgr robots home|check` only (docs/porting.md, timed there).
# Schema: docs/robot_yaml.md. Units: SI (rad, N m/rad, N m s/rad, N m, kg m^2).
name: ur10-bgrhand
description:
  - file: python://example-robot-data/cmeel.prefix/share/example-robot-data/robots/ur_description/urdf/ur10_robot.urdf
  - part: bgr_hand
    parent_link: tool0
    rpy: [0.0, 0.0, 0.0]
mount: {pos: [0.0, 0.0, 0.0], rpy: [0.0, 0.0, 0.0]}
arm:
  base_link: base_link
  flange_link: tool0
  joints: [shoulder_pan_joint, shoulder_lift_joint, elbow_joint, wrist_1_joint, wrist_2_joint, wrist_3_joint]
  home: [-0.5511, -1.5008, 2.0672, -0.5664, -0.8129, -1.5709]
  kp: [600, 600, 400, 150, 150, 100]
  kd: [79, 106, 59, 9.6, 9.5, 6.4]        # bgr robots check: near-critical at home
  armature: 0.1
# PyBullet: the base and shoulder hulls overlap by 1.7 mm at every posture (bgr robots check).
collision_exclude:
  - [base_link, shoulder_link]
