# The real robot of the reference setup: Flexiv Rizon 4 + ROBOTIS HX5-D20 right hand, vendor URDFs
# with their meshes, read from the asset directory (--asset-dir DIR or BGR_ASSET_DIR; the shared
# assets folder holds rizon4/ and hx5_d20_right/). Same joints, gains and postures as default.yaml.
# Schema: docs/robot_yaml.md. Units: SI (rad, N m/rad, N m s/rad, N m, kg m^2).
name: rizon4-hx5
description:
  - file: asset://rizon4/rizon4.urdf
  - file: asset://hx5_d20_right/hx5_d20_right.urdf
    parent_link: flange          # the hand's z axis (finger direction) continues the flange z axis
    pos: [0.0, 0.0, 0.0]
    rpy: [0.0, 0.0, 0.0]
mount: {pos: [0.0, 0.0, 0.0], rpy: [0.0, 0.0, 0.0]}

arm:
  base_link: base_link
  flange_link: flange
  joints: [joint1, joint2, joint3, joint4, joint5, joint6, joint7]
  # The default robot's home (same kinematics): palm about (0.50, 0.00, 0.30) m facing straight down.
  home: [-1.1221, -1.2116, 1.2848, 1.647, 0.3987, 0.1512, -1.8687]
  kp: [600.0, 600.0, 400.0, 400.0, 150.0, 150.0, 100.0]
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

hand:
  joints: [finger_r_joint1, finger_r_joint2, finger_r_joint3, finger_r_joint4,        # thumb
           finger_r_joint5, finger_r_joint6, finger_r_joint7, finger_r_joint8,        # index
           finger_r_joint9, finger_r_joint10, finger_r_joint11, finger_r_joint12,     # middle
           finger_r_joint13, finger_r_joint14, finger_r_joint15, finger_r_joint16,    # ring
           finger_r_joint17, finger_r_joint18, finger_r_joint19, finger_r_joint20]    # little
  kp: 3.0                    # N m/rad
  kd: 0.16
  effort: 2.0                # N m (the HX5 URDF's 1000 is a placeholder)
  armature: 0.002            # servo reflected inertia, kg m^2
  damping: 0.0               # overrides the HX5 URDF's <dynamics damping="0.05">
  v_max: 2.5                 # rad/s (Eq. 4)
  slow_down_distance: 0.2    # rad (d in Eq. 4)
  # Splayed and open, clear of a top-down approach (the default robot's posture; see default.yaml
  # for the HX5 thumb joints): thumb almost flat beside the palm, splayed out sideways and turned
  # 0.3 rad so that it curls toward the middle finger when it swings down; outer fingers
  # abducted away from the middle, all fingers slightly curved.
  pregrasp:
    finger_r_joint1: 0.3
    finger_r_joint2: -0.2
    finger_r_joint3: 0.1
    finger_r_joint4: 0.1
    finger_r_joint5: -0.3
    finger_r_joint6: 0.15
    finger_r_joint7: 0.15
    finger_r_joint8: 0.1
    finger_r_joint9: -0.1
    finger_r_joint10: 0.15
    finger_r_joint11: 0.15
    finger_r_joint12: 0.1
    finger_r_joint13: 0.1
    finger_r_joint14: 0.15
    finger_r_joint15: 0.15
    finger_r_joint16: 0.1
    finger_r_joint17: 0.3
    finger_r_joint18: 0.15
    finger_r_joint19: 0.15
    finger_r_joint20: 0.1
  # Closed posture of the scripted-closure baseline (default.yaml's): thumb swung down through the
  # palm normal, curled moderately toward the middle finger; fingers closed into a fist.
  close: [0.3, -1.57, 0.6, 0.4, 0.0, 1.6, 1.3, 1.0, 0.0, 1.6, 1.3, 1.0, 0.0, 1.6, 1.3, 1.0, 0.0, 1.6, 1.3, 1.0]
  # Centre of the base unit's palm face (mesh surface at x = 0.018 m); z = palm normal (hand +x,
  # the side the fingers close toward), x = toward the fingers (hand +z).
  palm:
    link: hx5_d20_right_base
    pos: [0.018, -0.001, 0.05]
    quat: [0.0, 0.7071067811865476, 0.0, 0.7071067811865476]
  # Order = order of the contact flags. Weights favour the inner hand: the palm and the distal pads
  # enclose and hold an object (1.0); middle phalanges wrap it (0.75); proximal phalanges and the
  # thumb's base links (thenar side of the palm) touch it early, often while still pushing it (0.5);
  # the finger abduction links sit in the palm and touch objects only with their sides (0.25).
  contact_links:
    hx5_d20_right_base: 1.0
    finger_r_link1: 0.5
    finger_r_link2: 0.5
    finger_r_link3: 0.75
    finger_r_link4: 1.0
    finger_r_link5: 0.25
    finger_r_link6: 0.5
    finger_r_link7: 0.75
    finger_r_link8: 1.0
    finger_r_link9: 0.25
    finger_r_link10: 0.5
    finger_r_link11: 0.75
    finger_r_link12: 1.0
    finger_r_link13: 0.25
    finger_r_link14: 0.5
    finger_r_link15: 0.75
    finger_r_link16: 1.0
    finger_r_link17: 0.25
    finger_r_link18: 0.5
    finger_r_link19: 0.75
    finger_r_link20: 1.0
  synergy: null

# The convex hulls of the vendor palm mesh and the thumb's second link (and, with the hand at
# zero, the little finger's second link) overlap at every posture; no engine could tell these
# contacts from real ones, so the pairs are excluded on all engines.
collision_exclude:
  - [hx5_d20_right_base, finger_r_link2]
  - [hx5_d20_right_base, finger_r_link18]
