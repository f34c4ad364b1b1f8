# The default hand as a part: ROBOTIS HX5-D20 right hand kinematics and inertials, primitive
# collision geometry (robots/procedural.py writes ../default/bgr_hand.urdf), rooted at
# hx5_d20_right_base, whose z axis points along the fingers and +x out of the palm. Mount it on any
# arm's flange with `- {part: bgr_hand, parent_link: FLANGE, rpy: [...]}`: the shipped hand policies
# (keyed to this hand, bgr.learn.checkpoint.hand_fingerprint) then run on that arm.
# Schema: docs/robot_yaml.md (Parts). Units: SI (rad, N m/rad, N m s/rad, N m, kg m^2).
name: bgr_hand
file: ../default/bgr_hand.urdf
hand:
  joints: [finger_r_joint1, finger_r_joint2, finger_r_joint3, finger_r_joint4,        # thumb
           finger_r_joint5, finger_r_joint6, finger_r_joint7, finger_r_joint8,        # index
           finger_r_joint9, finger_r_joint10, finger_r_joint11, finger_r_joint12,     # middle
           finger_r_joint13, finger_r_joint14, finger_r_joint15, finger_r_joint16,    # ring
           finger_r_joint17, finger_r_joint18, finger_r_joint19, finger_r_joint20]    # little
  kp: 3.0                    # N m/rad
  # Link inertia about each finger joint is 7e-6..5e-4 kg m^2, so armature dominates:
  # kd = 2 sqrt(kp (armature + I)) = 0.155..0.173; 0.16 gives damping ratio 0.92..1.03.
  kd: 0.16
  effort: 2.0                # N m (the HX5 URDF's 1000 is a placeholder)
  armature: 0.002            # servo reflected inertia, kg m^2
  damping: 0.0
  v_max: 2.5                 # rad/s (Eq. 4)
  slow_down_distance: 0.2    # rad (d in Eq. 4)
  # Splayed and open, clear of a top-down approach. HX5 thumb: joint1 turns the thumb about the
  # palm normal (it sets the direction the thumb curls, 0 = toward the fingers, + = across the palm
  # toward the little finger), joint2 swings it from lying beside the palm (0) down through the palm
  # normal (-pi/2), joints 3-4 curl it. Here the thumb lies almost flat, splayed out sideways
  # (joint2 -0.2: its tip 13 cm out from the palm centre and its underside 2 cm below the palm face
  # at the base, 4 cm at the tip, clear of the object under the palm), turned 0.3 rad so that when
  # it swings down it curls toward the middle finger; outer fingers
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
  # Closed posture of the scripted-closure baseline, one for every object: the thumb swings down
  # through the palm normal (joint2 -pi/2) on the wrist side of the object and curls moderately
  # toward the middle finger (0.6, 0.4: more curl makes it land on top of low objects); the
  # fingers close together into a fist (1.6, 1.3, 1.0). Empty, the fingertips end 2.7 cm below the
  # palm face and the thumb tip 9 cm below, so thumb and fingers pass without jamming; on an object
  # each joint stops at contact and its servo saturates (effort 2 N m = kp x 0.67 rad of lag).
  # Tuned with GraspLiftConfig.reach_offset (MuJoCo, default objects).
  close: [0.3, -1.57, 0.6, 0.4, 0.0, 1.6, 1.3, 1.0, 0.0, 1.6, 1.3, 1.0, 0.0, 1.6, 1.3, 1.0, 0.0, 1.6, 1.3, 1.0]
  # Centre of the palm box's face; z = palm normal (hand +x, the side the fingers close toward),
  # x = toward the fingers (hand +z).
  palm:
    link: hx5_d20_right_base
    pos: [0.015, -0.0025, 0.0475]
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
  synergy: ../default/synergy.npz   # Eq. 1 PCA basis of default/postures.yaml (docs/synergy.md)
