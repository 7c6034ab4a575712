# Eight projectors fixed in the cell, 350 mm from the part's centre: six on a ring at 35 deg
# elevation every 60 deg of azimuth, two at 70 deg. Each is a point source with the recipe's
# pattern; a pose takes one exposure per source that shows it something. Their housings are not
# in the robot's collision model (the planner checks the arm against the cell as it is today).
name: ring-projectors
description: eight projectors fixed around the part (35 and 70 deg elevation), camera on the robot
exposure_us: 41700
lights:
  - {name: p0, kind: projector, resolution_px: [1920, 1080], throw: 1.875, mount: {at: cell, pose_base: [0.2867, -0.45, 0.2608, -1.6433, -1.6433, 0.8554]}}
  - {name: p1, kind: projector, resolution_px: [1920, 1080], throw: 1.875, mount: {at: cell, pose_base: [0.1434, -0.2017, 0.2608, -0.671, -2.5043, 1.3037]}}
  - {name: p2, kind: projector, resolution_px: [1920, 1080], throw: 1.875, mount: {at: cell, pose_base: [-0.1434, -0.2017, 0.2608, -0.671, 2.5043, -1.3037]}}
  - {name: p3, kind: projector, resolution_px: [1920, 1080], throw: 1.875, mount: {at: cell, pose_base: [-0.2867, -0.45, 0.2608, -1.6433, 1.6433, -0.8554]}}
  - {name: p4, kind: projector, resolution_px: [1920, 1080], throw: 1.875, mount: {at: cell, pose_base: [-0.1434, -0.6983, 0.2608, -2.1223, 0.5687, -0.296]}}
  - {name: p5, kind: projector, resolution_px: [1920, 1080], throw: 1.875, mount: {at: cell, pose_base: [0.1434, -0.6983, 0.2608, -2.1223, -0.5687, 0.296]}}
  - {name: p6, kind: projector, resolution_px: [1920, 1080], throw: 1.875, mount: {at: cell, pose_base: [0.1197, -0.45, 0.3889, -2.0316, -2.0316, 0.3582]}}
  - {name: p7, kind: projector, resolution_px: [1920, 1080], throw: 1.875, mount: {at: cell, pose_base: [-0.1197, -0.45, 0.3889, -2.0316, 2.0316, -0.3582]}}
