# The project's own procedural robot: the default arm part (Flexiv Rizon 4 kinematics) with the
# default hand part (ROBOTIS HX5-D20 right hand kinematics) on its flange, primitive collision
# geometry (robots/procedural.py writes both URDFs). The arm and hand sections come from
# parts/bgr_arm.yaml and parts/bgr_hand.yaml; a key given here would override the part's.
# Schema: docs/robot_yaml.md. Units: SI (rad, N m/rad, N m s/rad, N m, kg m^2).
name: bgr-default
description:
  - part: bgr_arm
  - part: bgr_hand
    parent_link: flange          # the hand's z axis (finger direction) continues the flange z axis
mount: {pos: [0.0, 0.0, 0.0], rpy: [0.0, 0.0, 0.0]}   # base on the table top (z = 0)
