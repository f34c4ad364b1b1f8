# The default robot on a 30 degree wedge: base pitched 30 deg toward the table (+x), raised 5 cm so
# the tilted base clears the table top. The palm still faces straight down; the workspace moves
# 10 cm out, where the leaning arm reaches. Schema: docs/robot_yaml.md (workspace).
name: bgr-default-tilted
description:
  - part: bgr_arm
  - part: bgr_hand
    parent_link: flange
mount: {pos: [0.0, 0.0, 0.05], rpy: [0.0, 0.5236, 0.0]}
workspace:
  spawn_x: [0.55, 0.70]
  spawn_y: [-0.12, 0.12]
  palm: {pos: [0.60, 0.0, 0.30], rpy: [3.14159, 0.0, 1.83260]}   # the default palm pose, 10 cm out
arm:
  home: [-1.5777, -0.9548, 1.7484, 1.8222, 0.5080, 0.0717, -2.0743]   # bgr robots home
  kd: [60.0, 65.0, 48.0, 48.0, 11.0, 11.0, 6.5]   # joint1's inertia drops to 1.47 tilted: bgr robots check's kd
