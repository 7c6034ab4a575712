# Today's cell: the projector rides 60 mm beside the camera on the tool, aimed at the 300 mm
# working distance (cell.lighting.DEFAULT_LIGHTS; every recipe up to emblem v6 used it).
name: tool-projector
description: projector on the tool, 60 mm beside the camera (today's cell)
exposure_us: 41700
lights:
  - {name: projector, kind: projector, resolution_px: [1920, 1080], throw: 1.875,
     mount: {at: tool, offset_mm: [60, 0, 0], aim_mm: 300}}
