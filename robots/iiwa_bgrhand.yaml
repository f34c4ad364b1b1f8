# KUKA LBR iiwa 14 (pybullet_data's kuka_iiwa/model.urdf) with the default hand part on its flange
# (4.5 cm beyond link 7's frame), 2 cm off its axis toward the palm normal. Needs pybullet (pip install 'bgr[pybullet]').
# Schema: docs/robot_yaml.md. Units: SI (rad, N m/rad, N m s/rad, N m, kg m^2).
name: iiwa-bgrhand
description:
  - file: python://pybullet_data/kuka_iiwa/model.urdf
  - part: bgr_hand
    parent_link: lbr_iiwa_link_7
    pos: [0.02, 0.0, 0.045]      # 2 cm adapter offset along the palm normal: link 6's housing (round about
    rpy: [0.0, 0.0, 0.0]         # the flange axis) reached 5.3 cm below the palm face at every hand turn
mount: {pos: [0.0, 0.0, 0.0], rpy: [0.0, 0.0, 0.0]}
arm:
  base_link: lbr_iiwa_link_0
  flange_link: lbr_iiwa_link_7
  joints: [lbr_iiwa_joint_1, lbr_iiwa_joint_2, lbr_iiwa_joint_3, lbr_iiwa_joint_4, lbr_iiwa_joint_5,
           lbr_iiwa_joint_6, lbr_iiwa_joint_7]
  home: [2.1130, -1.3180, 1.2388, 1.6100, 0.3314, -1.3494, 1.2310]   # bgr robots home
  kp: [600, 600, 400, 400, 150, 150, 100]
  kd: [76, 65, 36, 37, 10, 10, 6.4]           # bgr robots check: near-critical at home
  armature: 0.1
collision_exclude:
  - [lbr_iiwa_link_0, lbr_iiwa_link_1]   # their hulls overlap at every posture (10 mm MuJoCo, 12 mm PyBullet at home)
