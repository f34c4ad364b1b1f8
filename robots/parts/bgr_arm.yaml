# The default arm as a part: Flexiv Rizon 4 kinematics and inertials, primitive collision geometry
# (robots/procedural.py writes ../default/bgr_arm.urdf), base_link .. flange. A robot YAML lists it
# as `- part: bgr_arm` in its description; any key of its `arm:` section may be overridden there.
# Schema: docs/robot_yaml.md (Parts). Units: SI (rad, N m/rad, N m s/rad, N m, kg m^2).
name: bgr_arm
file: ../default/bgr_arm.urdf
arm:
  base_link: base_link
  flange_link: flange
  joints: [joint1, joint2, joint3, joint4, joint5, joint6, joint7]
  # Palm centre at (0.50, 0.00, 0.30) m, palm normal straight down, fingers pointing 105 deg from +x
  # (to the robot's left, as a right hand reaching forward). The wrist stays above the palm plane
  # (link7 reaches 3.5 cm below it) and every joint is >= 1.0 rad from its limits.
  home: [-1.1221, -1.2116, 1.2848, 1.647, 0.3987, 0.1512, -1.8687]
  # Tracks a 0.375 m/s palm motion within 7.3 mm under gravity compensation (MuJoCo, 4 ms step).
  kp: [600.0, 600.0, 400.0, 400.0, 150.0, 150.0, 100.0]
  # Near-critical at home: kd = 2 sqrt(kp (M_ii + armature)).
  kd: [75.0, 65.0, 48.0, 48.0, 11.0, 11.0, 6.5]
  # effort: URDF <limit effort> (123, 123, 64, 64, 39, 39, 39 N m)
  armature: 0.1              # harmonic-drive reflected inertia, kg m^2
  damping: 0.0
  # Trajectory limits of the jerk-limited smoother (bgr.control.trajectory; docs/robot_yaml.md).
  # Velocity: the Rizon 4 data sheet (120, 120, 140, 140, 280, 280, 280 deg/s, = the URDF's
  # <limit velocity>).
  max_velocity: [2.0944, 2.0944, 2.4435, 2.4435, 4.8869, 4.8869, 4.8869]   # rad/s
  # Acceleration and jerk are not on the data sheet. They must let the smoother follow the low-level
  # controller's own moves: its palm twist brakes within linear_slowdown (5 cm at 0.3 m/s, a 0.17 s time
  # constant), i.e. up to ARM_QD_MAX / 0.17 s = 9 rad/s^2 at the 1.5 rad/s joint bound; 10 rad/s^2, reached
  # in 67 ms (less than a 84 ms policy step) at 150 rad/s^3. (3 rad/s^2 and 30 rad/s^3 lagged the command
  # by up to 15 cm of palm travel and cost grasps of moved objects.) Well inside what the joints' torques
  # allow: effort / (M_ii + armature) at home is 45 rad/s^2 (joint3) to 380 rad/s^2 (joint7) in MuJoCo.
  max_acceleration: 10.0     # rad/s^2
  max_jerk: 150.0            # rad/s^3
