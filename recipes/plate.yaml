# The 12 mm test plate of the paper's study, inspected from straight above.
# Provisional schema (the recipe engine's issue formalises it): id is what the PLC requests in
# input register 0; pattern is what the screen generates; captures are planned viewpoints.
id: 1
name: plate-12mm
version: 1
part:
  mesh: builtin:plate-12mm
  material: metal
pattern:
  kind: interlaced-xy
  cell_px: 6          # one region of the grid on the screen, in screen pixels
  levels: 120         # Table 3: 120 wavelengths for 0.1 mm regions on a 12 mm plate
  colour: true
  brightness_pct: 80
captures:
  - {yaw_deg: 0, pitch_deg: 0, standoff_mm: 300}
