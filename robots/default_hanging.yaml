# The default robot hanging from above: base upside down 0.8 m over the table edge (x = 0). The
# palm faces straight down as on the table; the workspace moves 5 cm out, under the reach of the
# hanging arm without folding it through the base. Schema: docs/robot_yaml.md (workspace).
name: bgr-default-hanging
description:
  - part: bgr_arm
  - part: bgr_hand
    parent_link: flange
mount: {pos: [0.0, 0.0, 0.8], rpy: [3.14159, 0.0, 0.0]}
workspace:
  spawn_x: [0.50, 0.65]
  spawn_y: [-0.12, 0.12]
  palm: {pos: [0.55, 0.0, 0.30], rpy: [3.14159, 0.0, 1.83260]}   # the default palm pose, 5 cm out
arm:
  home: [-2.0601, 1.4947, 1.4863, 1.5745, -0.0564, 0.2368, -1.6572]   # bgr robots home
