# Planned by `cell plan` for builtin:emblem (metal interlaced-xy 0.1 mm x 120).
# Captures are in the order the robot takes them; docs/planning.md explains the method.
schema: cell-recipe/1
id: 13998
name: emblem-interlaced-xy
version: 1
part: {mesh: parts/emblem.ply, material: metal}
pattern: {kind: interlaced-xy, rog_mm: 0.1, levels: 120, colour: true, brightness_pct: 80}
camera: {exposure_us: 10000, gain_db: 0, pixel_format: rgb8}
captures:
- yaw_deg: 0.0
  pitch_deg: 10.0
  standoff_mm: 300.0
  roi: {x_px: 504, y_px: 280, width_px: 1480, height_px: 1488}
- yaw_deg: 40.0
  pitch_deg: 10.0
  standoff_mm: 300.0
  roi: {x_px: 608, y_px: 504, width_px: 1320, height_px: 1144}
- yaw_deg: 40.0
  pitch_deg: 0.0
  standoff_mm: 300.0
  roi: {x_px: 560, y_px: 504, width_px: 1352, height_px: 1136}
- yaw_deg: -70.0
  pitch_deg: 20.0
  standoff_mm: 300.0
  roi: {x_px: 728, y_px: 712, width_px: 1112, height_px: 568}
- yaw_deg: 40.0
  pitch_deg: 20.0
  standoff_mm: 300.0
  roi: {x_px: 616, y_px: 496, width_px: 1312, height_px: 1144}
- yaw_deg: 50.0
  pitch_deg: 50.0
  standoff_mm: 300.0
  roi: {x_px: 744, y_px: 592, width_px: 1064, height_px: 920}
- yaw_deg: 60.0
  pitch_deg: 60.0
  standoff_mm: 300.0
  roi: {x_px: 776, y_px: 696, width_px: 984, height_px: 720}
- yaw_deg: -20.0
  pitch_deg: 50.0
  standoff_mm: 300.0
  roi: {x_px: 752, y_px: 360, width_px: 1064, height_px: 1240}
- yaw_deg: -50.0
  pitch_deg: 30.0
  standoff_mm: 300.0
  roi: {x_px: 704, y_px: 504, width_px: 1160, height_px: 960}
- yaw_deg: 60.0
  pitch_deg: -60.0
  standoff_mm: 300.0
  roi: {x_px: 688, y_px: 688, width_px: 968, height_px: 728}
- yaw_deg: 10.0
  pitch_deg: -60.0
  standoff_mm: 300.0
  roi: {x_px: 760, y_px: 392, width_px: 840, height_px: 1208}
- yaw_deg: -30.0
  pitch_deg: -30.0
  standoff_mm: 300.0
  roi: {x_px: 528, y_px: 344, width_px: 1288, height_px: 1272}
- yaw_deg: -70.0
  pitch_deg: -30.0
  standoff_mm: 300.0
  roi: {x_px: 584, y_px: 712, width_px: 1144, height_px: 568}
- yaw_deg: -70.0
  pitch_deg: -70.0
  standoff_mm: 300.0
  roi: {x_px: 720, y_px: 768, width_px: 1000, height_px: 488}
# Detection, set from the sensor and the defects of interest (docs/shift.md): bands of 6 DN or 5
# taught sigmas (shot noise at the emblem's diffuse level is about 0.5 DN), 1 px edge tolerance,
# and blobs of at least 8 px: the smallest defect of interest, a 0.45 mm x 0.1 mm crack, covers
# about 10 px at 15 px/mm.
detection: {abs_bright: 6, abs_dark: 6, var_bright: 5, var_dark: 5, edge_px: 1, min_area_px: 8, local_shift_px: 2}
golden: {path: golden/emblem-interlaced-xy}
plan:
  tool: cell plan
  px_per_mm: 15.0
  chi: 0.8
  study: docs/study/success.csv.gz
  study_sha256_16: 42d5d08d512f09af
  study_map: metal interlaced-xy 0.1 mm x 120
  defects: [colour, crack, crater]
  aggregate: mean
  coverage_pct: 94.0542
  inspectable_mm2: 5358.36
  optimum_captures: 14
  greedy_captures: 19
  tour_s: 35.554
  travel_model: robot twin moveJ
