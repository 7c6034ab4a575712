# A deflectometry head: a 13.3 inch LCD (1920 x 1080 at 0.153 mm: 294 x 165 mm) carried on the
# tool in the camera's image plane, the camera looking through a hole at its centre; the part
# reflects the screen's pattern into the camera.
name: tool-screen
description: 13.3 inch pattern screen on the tool around the camera (deflectometry head)
exposure_us: 41700
lights:
  - {name: screen, kind: screen, resolution_px: [1920, 1080], pixel_pitch_mm: 0.153,
     body_mm: [300, 170, 20], mount: {at: tool, offset_mm: [0, 0, 0], tilt_deg: [0, 0, 0]}}
