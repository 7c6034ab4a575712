# The emblem's demo recipe: the two poses of emblem-interlaced-xy v6 that see the most of the
# part (yaw 10 and -10 at pitch 0, the largest sensor regions), each under both pattern phases.
# It exists so that `make demo` runs every device behind its real wire, teach included, in a
# few minutes on a 2-core machine; it inspects far less of the part than v6 (see notes).
schema: cell-recipe/1
id: 13999
name: emblem-demo
version: 1
part: {mesh: parts/emblem.ply, material: metal}
pattern: {kind: interlaced-xy, rog_mm: 0.6, levels: 20, colour: true, brightness_pct: 80}
camera: {exposure_us: 41700, gain_db: 0, pixel_format: rgb8}
captures:
- yaw_deg: 10.0
  pitch_deg: 0.0
  standoff_mm: 300.0
  roi: {x_px: 504, y_px: 352, width_px: 1448, height_px: 1320}
- yaw_deg: 10.0
  pitch_deg: 0.0
  standoff_mm: 300.0
  roi: {x_px: 504, y_px: 352, width_px: 1448, height_px: 1320}
  pattern_shift: {x: 0.5, y: 0.5}
- yaw_deg: -10.0
  pitch_deg: 0.0
  standoff_mm: 300.0
  roi: {x_px: 504, y_px: 376, width_px: 1448, height_px: 1320}
- yaw_deg: -10.0
  pitch_deg: 0.0
  standoff_mm: 300.0
  roi: {x_px: 504, y_px: 376, width_px: 1448, height_px: 1320}
  pattern_shift: {x: 0.5, y: 0.5}
detection: {abs_bright: 6, abs_dark: 6, var_bright: 7, var_dark: 7, edge_px: 0, min_area_px: 8, local_shift_px: 1, envelope: true, envelope_dn: 3}
notes: >-
  v1 (2026-12-18): captures 0, 1, 14 and 15 of emblem-interlaced-xy v6, detection as v6. Its
  covered area is the planner's rule for these two poses (no coverage audit): cell line seeds
  its defects there. For the whole part use emblem-interlaced-xy.
golden: {path: golden/emblem-demo}
plan:
  tool: subset of emblem-interlaced-xy v6 (planned by cell plan)
  px_per_mm: 15.0
  chi: 0.8
  detect_dn: 6
  study: docs/study/cell-geometry/success.csv.gz
  study_sha256_16: 84a756afdd41a04d
  study_map: metal interlaced-xy 0.6 mm x 20
  defects: [colour, crack, crater]
  aggregate: mean
  travel_model: robot twin moveJ
  phases: 2
