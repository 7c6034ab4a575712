# The 12 mm test plate of the paper's study, inspected from straight above (docs/recipes.md).
schema: cell-recipe/1
id: 1
name: plate-12mm
version: 1
part:
  mesh: builtin:plate-12mm
  material: metal
pattern:
  kind: interlaced-xy
  rog_mm: 0.1         # one region of lighting on the part (Table 3)
  levels: 120         # Table 3: 120 wavelengths for 0.1 mm regions on a 12 mm plate
  colour: true
  brightness_pct: 80
camera:
  exposure_us: 2000
  gain_db: 0
  pixel_format: rgb8
captures:
  - {yaw_deg: 0, pitch_deg: 0, standoff_mm: 300}
detection:
  min_area_px: 3
golden:
  path: golden/plate-12mm
