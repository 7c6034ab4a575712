# The deflectometry head of tool-screen.yaml brought to 200 mm from the part (a lens of shorter
# focal length keeps the planner's scale): the 294 x 165 mm screen then spans +-36 x +-22 deg
# seen from the part instead of +-26 x +-15 deg at 300 mm, so one pose lights, in reflection,
# normals over about twice the solid angle; the head reaches less at steep tilts (its screen
# nears the part's plane). Depth of field is not in the planner's check.
name: tool-screen-200
description: 13.3 inch pattern screen on the tool around the camera, 200 mm from the part
exposure_us: 41700
standoff_mm: 200
lights:
  - {name: screen, kind: screen, resolution_px: [1920, 1080], pixel_pitch_mm: 0.153,
     body_mm: [300, 170, 20], mount: {at: tool, offset_mm: [0, 0, 0], tilt_deg: [0, 0, 0]}}
