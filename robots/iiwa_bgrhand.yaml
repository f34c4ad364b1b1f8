# KUKA LBR iiwa 14 (pybullet_data's kuka_iiwa/model.urdf) with the default hand part on its flange
# (4.5 cm beyond link 7's frame), turned -45 deg about it. Needs pybullet (pip install 'bgr[pybullet]').
# Schema: docs/robot_yaml.md. Units: SI (rad, N m/rad, N m s/rad, N m, kg m^2).
name: iiwa-bgrhand
description:
  - file: python://pybullet_data/kuka_iiwa/model.urdf
  - part: bgr_hand
    parent_link: lbr_iiwa_link_7
    pos: [0.0, 0.0, 0.045]
    rpy: [0.0, 0.0, -0.785]      # link 6 reached 5.4 cm below the palm face with the hand at 0
mount: {pos: [0.0, 0.0, 0.0], rpy: [0.0, 0.0, 0.0]}
arm:
  base_link: lbr_iiwa_link_0
  flange_link: lbr_iiwa_link_7
  joints: [lbr_iiwa_joint_1, lbr_iiwa_joint_2, lbr_iiwa_joint_3, lbr_iiwa_joint_4, lbr_iiwa_joint_5,
           lbr_iiwa_joint_6, lbr_iiwa_joint_7]
  home: [2.0870, -1.4534, 1.3355, 1.6058, 0.1754, -1.3162, 2.1099]   # bgr robots home
  kp: [600, 600, 400, 400, 150, 150, 100]
  kd: [76, 65, 36, 37, 10, 10, 6.4]           # bgr robots check: near-critical at home
  armature: 0.1
