# The default robot mounted on the table's side edge (base centre on the edge at y = -0.6 m, facing
# +y, across the table): the default workspace turned and moved with it, so the same joint home
# puts the palm over the moved spawn box. Schema: docs/robot_yaml.md (workspace).
name: bgr-default-side
description:
  - part: bgr_arm
  - part: bgr_hand
    parent_link: flange
mount: {pos: [0.55, -0.6, 0.0], rpy: [0.0, 0.0, 1.5708]}
workspace:
  # The default box (x 0.45..0.60, y -0.12..0.12 in front of the base) in the turned base frame.
  spawn_x: [0.43, 0.67]
  spawn_y: [-0.15, 0.0]
  palm: {pos: [0.55, -0.10, 0.30], rpy: [3.14159, 0.0, -2.87979]}   # the default palm, turned with the base
arm:
  home: [-1.1221, -1.2116, 1.2848, 1.6470, 0.3987, 0.1513, -1.8687]   # bgr robots home
