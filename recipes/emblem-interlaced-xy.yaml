# Planned by `cell plan` for builtin:emblem (metal interlaced-xy 0.1 mm x 120).
# Captures are in the order the robot takes them; docs/planning.md explains the method.
schema: cell-recipe/1
id: 13998
name: emblem-interlaced-xy
version: 1
part: {mesh: parts/emblem.ply, material: metal}
pattern: {kind: interlaced-xy, rog_mm: 0.6, levels: 20, colour: true, brightness_pct: 80}
camera: {exposure_us: 41700, gain_db: 0, pixel_format: rgb8}
captures:
- yaw_deg: 40.0
  pitch_deg: 10.0
  standoff_mm: 300.0
  roi: {x_px: 600, y_px: 496, width_px: 1328, height_px: 1152}
- yaw_deg: 0.0
  pitch_deg: 10.0
  standoff_mm: 300.0
  roi: {x_px: 504, y_px: 280, width_px: 1480, height_px: 1488}
- yaw_deg: -60.0
  pitch_deg: 50.0
  standoff_mm: 300.0
  roi: {x_px: 744, y_px: 608, width_px: 1064, height_px: 768}
- yaw_deg: -20.0
  pitch_deg: 50.0
  standoff_mm: 300.0
  roi: {x_px: 744, y_px: 352, width_px: 1072, height_px: 1264}
- yaw_deg: 60.0
  pitch_deg: 60.0
  standoff_mm: 300.0
  roi: {x_px: 768, y_px: 688, width_px: 1016, height_px: 728}
- yaw_deg: 50.0
  pitch_deg: 50.0
  standoff_mm: 300.0
  roi: {x_px: 744, y_px: 592, width_px: 1064, height_px: 920}
- yaw_deg: 40.0
  pitch_deg: 20.0
  standoff_mm: 300.0
  roi: {x_px: 616, y_px: 496, width_px: 1312, height_px: 1144}
- yaw_deg: -40.0
  pitch_deg: 20.0
  standoff_mm: 300.0
  roi: {x_px: 624, y_px: 408, width_px: 1304, height_px: 1144}
- yaw_deg: -60.0
  pitch_deg: 20.0
  standoff_mm: 300.0
  roi: {x_px: 720, y_px: 576, width_px: 1120, height_px: 800}
- yaw_deg: 40.0
  pitch_deg: -30.0
  standoff_mm: 300.0
  roi: {x_px: 552, y_px: 496, width_px: 1256, height_px: 1136}
- yaw_deg: 60.0
  pitch_deg: -60.0
  standoff_mm: 300.0
  roi: {x_px: 688, y_px: 688, width_px: 984, height_px: 728}
- yaw_deg: -10.0
  pitch_deg: -60.0
  standoff_mm: 300.0
  roi: {x_px: 760, y_px: 376, width_px: 840, height_px: 1168}
- yaw_deg: -70.0
  pitch_deg: -30.0
  standoff_mm: 300.0
  roi: {x_px: 584, y_px: 712, width_px: 1168, height_px: 568}
- yaw_deg: -30.0
  pitch_deg: -30.0
  standoff_mm: 300.0
  roi: {x_px: 528, y_px: 344, width_px: 1304, height_px: 1288}
detection: {abs_bright: 6, abs_dark: 6, var_bright: 5, var_dark: 5, edge_px: 1, min_area_px: 8, local_shift_px: 2}
notes: >-
  Captures planned with the study's 0.1 mm map (the planner's best, 14 captures); the cell
  shows 0.6 mm regions (9 px at 15 px/mm) because a 1.5 px pattern turns the placement's
  sub-pixel motion into a variation band wider than the defects' signal (docs/shift.md).
  The shift seeds and scores defects on what these captures inspect by the 0.6 mm map.
  Exposure 41.7 ms: the metal's diffuse reflection ((1 - s) x albedo = 0.15 of a white's)
  under full light at normal incidence at 50 % of full scale (4.17 x the study's exposure).
  local_shift_px 2: 3 sigma of the 0.05 mm placement at 15 px/mm.
golden: {path: golden/emblem-interlaced-xy}
plan:
  tool: cell plan
  px_per_mm: 15.0
  chi: 0.8
  detect_dn: 1
  study: docs/study/success.csv.gz
  study_sha256_16: 89942519cde33aab
  study_map: metal interlaced-xy 0.1 mm x 120
  defects: [colour, crack, crater]
  aggregate: mean
  coverage_pct: 94.3249
  inspectable_mm2: 5358.36
  optimum_captures: 13
  greedy_captures: 19
  tour_s: 36.14
  travel_model: robot twin moveJ
