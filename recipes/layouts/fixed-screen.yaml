# A large fixed screen: a 32 inch LCD (3840 x 2160 at 0.1845 mm: 708 x 398 mm) 450 mm above the
# part, facing down; the robot carries the camera between it and the part.
name: fixed-screen
description: 32 inch pattern screen fixed above the part, the camera on the robot
exposure_us: 41700
lights:
  - {name: screen, kind: screen, resolution_px: [3840, 2160], pixel_pitch_mm: 0.1845,
     body_mm: [720, 410, 40], mount: {at: cell, pose_base: [0.0, -0.45, 0.51, 3.1416, 0.0, 0.0]}}
