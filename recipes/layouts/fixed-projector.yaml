# One projector fixed 500 mm above the part, looking straight down; the robot carries the camera
# only (its tool is the camera alone).
name: fixed-projector
description: one projector fixed above the part, the camera on the robot
exposure_us: 41700
lights:
  - {name: projector, kind: projector, resolution_px: [1920, 1080], throw: 1.875,
     mount: {at: cell, pose_base: [0.0, -0.45, 0.56, 3.1416, 0.0, 0.0]}}
