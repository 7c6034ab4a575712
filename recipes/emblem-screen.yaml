# Planned by `cell plan` for builtin:emblem (physics (screen in reflection): metal interlaced-xy x 20, interlaced-xy regions of 97.6 mm, 2 shifts at x1/x8, chosen per pose).
# Captures are in the order the robot takes them; docs/planning.md explains the method.
# v2 (2026-12-24): the head at 200 mm (recipes/layouts/tool-screen-200.yaml), the screen rated where
# the camera twin draws it; planned with
#   cell plan emblem --config cell/data/sim-cell-screen.yaml --layout recipes/layouts/tool-screen-200.yaml \
#     --admissibility physics --exposure-us 41700 --step-deg 20 --limit-deg 60 --time-limit-s 30 \
#     --coverage 0.95 --joint-speed 3.14 --joint-accel 4 --id 14016 --name emblem-screen
# (docs/planning/design.md, docs/decisions/0008-emblem-cell-layout.md).
schema: cell-recipe/1
id: 14016
name: emblem-screen
version: 2
part: {mesh: parts/emblem.ply, material: metal}
pattern: {kind: interlaced-xy, rog_mm: 97.614, levels: 20, colour: true, brightness_pct: 80}
camera: {exposure_us: 41700, gain_db: 0, pixel_format: rgb8}
captures:
- yaw_deg: 20.0
  pitch_deg: 0.0
  standoff_mm: 200.0
  roi: {x_px: 488, y_px: 384, width_px: 1472, height_px: 1392}
  exposure_us: 279012.4
- yaw_deg: 20.0
  pitch_deg: 0.0
  standoff_mm: 200.0
  roi: {x_px: 488, y_px: 384, width_px: 1472, height_px: 1392}
  exposure_us: 279012.4
  pattern_shift: {x: 0.5, y: 0.5}
- yaw_deg: 60.0
  pitch_deg: 0.0
  standoff_mm: 200.0
  roi: {x_px: 608, y_px: 696, width_px: 1232, height_px: 816}
  exposure_us: 279012.4
- yaw_deg: 60.0
  pitch_deg: 0.0
  standoff_mm: 200.0
  roi: {x_px: 608, y_px: 696, width_px: 1232, height_px: 816}
  exposure_us: 279012.4
  pattern_shift: {x: 0.5, y: 0.5}
- yaw_deg: 60.0
  pitch_deg: -20.0
  standoff_mm: 200.0
  roi: {x_px: 688, y_px: 696, width_px: 1176, height_px: 808}
  exposure_us: 279012.4
- yaw_deg: 60.0
  pitch_deg: -20.0
  standoff_mm: 200.0
  roi: {x_px: 688, y_px: 696, width_px: 1176, height_px: 808}
  exposure_us: 279012.4
  pattern_shift: {x: 0.5, y: 0.5}
- yaw_deg: 60.0
  pitch_deg: -40.0
  standoff_mm: 200.0
  roi: {x_px: 704, y_px: 712, width_px: 888, height_px: 760}
  exposure_us: 279012.4
- yaw_deg: 60.0
  pitch_deg: -40.0
  standoff_mm: 200.0
  roi: {x_px: 704, y_px: 712, width_px: 888, height_px: 760}
  exposure_us: 279012.4
  pattern_shift: {x: 0.5, y: 0.5}
- yaw_deg: 20.0
  pitch_deg: -60.0
  standoff_mm: 200.0
  roi: {x_px: 704, y_px: 656, width_px: 880, height_px: 1024}
  exposure_us: 279012.4
  via:
  - {yaw_deg: 40.0, pitch_deg: -40.0}
- yaw_deg: 20.0
  pitch_deg: -60.0
  standoff_mm: 200.0
  roi: {x_px: 704, y_px: 656, width_px: 880, height_px: 1024}
  exposure_us: 279012.4
  pattern_shift: {x: 0.5, y: 0.5}
- yaw_deg: -20.0
  pitch_deg: -60.0
  standoff_mm: 200.0
  roi: {x_px: 704, y_px: 368, width_px: 880, height_px: 1008}
  exposure_us: 279012.4
- yaw_deg: -20.0
  pitch_deg: -60.0
  standoff_mm: 200.0
  roi: {x_px: 704, y_px: 368, width_px: 880, height_px: 1008}
  exposure_us: 279012.4
  pattern_shift: {x: 0.5, y: 0.5}
- yaw_deg: -60.0
  pitch_deg: -40.0
  standoff_mm: 200.0
  roi: {x_px: 584, y_px: 576, width_px: 976, height_px: 768}
  exposure_us: 279012.4
  via:
  - {yaw_deg: -40.0, pitch_deg: -40.0}
- yaw_deg: -60.0
  pitch_deg: -40.0
  standoff_mm: 200.0
  roi: {x_px: 584, y_px: 576, width_px: 976, height_px: 768}
  exposure_us: 279012.4
  pattern_shift: {x: 0.5, y: 0.5}
- yaw_deg: -60.0
  pitch_deg: 40.0
  standoff_mm: 200.0
  roi: {x_px: 880, y_px: 584, width_px: 984, height_px: 760}
  exposure_us: 279012.4
- yaw_deg: -60.0
  pitch_deg: 40.0
  standoff_mm: 200.0
  roi: {x_px: 880, y_px: 584, width_px: 984, height_px: 760}
  exposure_us: 279012.4
  pattern_shift: {x: 0.5, y: 0.5}
- yaw_deg: -20.0
  pitch_deg: -20.0
  standoff_mm: 200.0
  roi: {x_px: 472, y_px: 272, width_px: 1392, height_px: 1392}
  exposure_us: 279012.4
- yaw_deg: -20.0
  pitch_deg: -20.0
  standoff_mm: 200.0
  roi: {x_px: 472, y_px: 272, width_px: 1392, height_px: 1392}
  exposure_us: 279012.4
  pattern_shift: {x: 0.5, y: 0.5}
- yaw_deg: -60.0
  pitch_deg: -20.0
  standoff_mm: 200.0
  roi: {x_px: 704, y_px: 544, width_px: 912, height_px: 808}
  exposure_us: 279012.4
- yaw_deg: -60.0
  pitch_deg: -20.0
  standoff_mm: 200.0
  roi: {x_px: 704, y_px: 544, width_px: 912, height_px: 808}
  exposure_us: 279012.4
  pattern_shift: {x: 0.5, y: 0.5}
- yaw_deg: 40.0
  pitch_deg: 40.0
  standoff_mm: 200.0
  roi: {x_px: 784, y_px: 568, width_px: 1104, height_px: 1072}
  exposure_us: 279012.4
- yaw_deg: 40.0
  pitch_deg: 40.0
  standoff_mm: 200.0
  roi: {x_px: 784, y_px: 568, width_px: 1104, height_px: 1072}
  exposure_us: 279012.4
  pattern_shift: {x: 0.5, y: 0.5}
- yaw_deg: 60.0
  pitch_deg: 40.0
  standoff_mm: 200.0
  roi: {x_px: 880, y_px: 704, width_px: 864, height_px: 760}
  exposure_us: 279012.4
- yaw_deg: 60.0
  pitch_deg: 40.0
  standoff_mm: 200.0
  roi: {x_px: 880, y_px: 704, width_px: 864, height_px: 760}
  exposure_us: 279012.4
  pattern_shift: {x: 0.5, y: 0.5}
- yaw_deg: 60.0
  pitch_deg: 20.0
  standoff_mm: 200.0
  roi: {x_px: 584, y_px: 696, width_px: 1160, height_px: 808}
  exposure_us: 279012.4
- yaw_deg: 60.0
  pitch_deg: 20.0
  standoff_mm: 200.0
  roi: {x_px: 584, y_px: 696, width_px: 1160, height_px: 808}
  exposure_us: 279012.4
  pattern_shift: {x: 0.5, y: 0.5}
- yaw_deg: 20.0
  pitch_deg: 60.0
  standoff_mm: 200.0
  roi: {x_px: 864, y_px: 656, width_px: 880, height_px: 1024}
  exposure_us: 279012.4
- yaw_deg: 20.0
  pitch_deg: 60.0
  standoff_mm: 200.0
  roi: {x_px: 864, y_px: 656, width_px: 880, height_px: 1024}
  exposure_us: 279012.4
  pattern_shift: {x: 0.5, y: 0.5}
- yaw_deg: -20.0
  pitch_deg: 60.0
  standoff_mm: 200.0
  roi: {x_px: 864, y_px: 368, width_px: 880, height_px: 1040}
  exposure_us: 279012.4
- yaw_deg: -20.0
  pitch_deg: 60.0
  standoff_mm: 200.0
  roi: {x_px: 864, y_px: 368, width_px: 880, height_px: 1040}
  exposure_us: 279012.4
  pattern_shift: {x: 0.5, y: 0.5}
- yaw_deg: -20.0
  pitch_deg: 20.0
  standoff_mm: 200.0
  roi: {x_px: 584, y_px: 272, width_px: 1392, height_px: 1392}
  exposure_us: 279012.4
  via:
  - {yaw_deg: 20.0, pitch_deg: -20.0}
- yaw_deg: -20.0
  pitch_deg: 20.0
  standoff_mm: 200.0
  roi: {x_px: 584, y_px: 272, width_px: 1392, height_px: 1392}
  exposure_us: 279012.4
  pattern_shift: {x: 0.5, y: 0.5}
- yaw_deg: -60.0
  pitch_deg: 20.0
  standoff_mm: 200.0
  roi: {x_px: 800, y_px: 560, width_px: 944, height_px: 792}
  exposure_us: 279012.4
- yaw_deg: -60.0
  pitch_deg: 20.0
  standoff_mm: 200.0
  roi: {x_px: 800, y_px: 560, width_px: 944, height_px: 792}
  exposure_us: 279012.4
  pattern_shift: {x: 0.5, y: 0.5}
motion: {joint_speed_rad_s: 3.14, joint_accel_rad_s2: 4.0}
golden: {path: golden/emblem-screen}
plan:
  tool: cell plan
  px_per_mm: 15.0
  chi: 0.8
  detect_dn: 6
  admissibility: physics
  physics: {rule: sim/admissibility.py, exposure_us: 41700.0, defect_mm: 0.45, band_dn: 6}
  faces: ../docs/planning/emblem-screen/emblem-screen.plan.faces.json
  study_map: 'physics (screen in reflection): metal interlaced-xy x 20, interlaced-xy regions of 97.6
    mm, 2 shifts at x1/x8, chosen per pose'
  defects: [colour, crack, crater]
  aggregate: mean
  coverage_pct: 95.3321
  inspectable_mm2: 5358.36
  optimum_captures: 17
  greedy_captures: 18
  tour_s: 2023.167
  travel_model: robot twin moveJ
  via_moves: 3
  colliding_moves: 2
  phases: 1
  exposures_per_pose:
  - shifts:
    - [0.0, 0.0]
    - [0.5, 0.5]
    brackets: [8.0]
    exposures: 2
    exposure_s: 0.558
    cycle_s: 0.791
  - shifts:
    - [0.0, 0.0]
    - [0.5, 0.5]
    brackets: [8.0]
    exposures: 2
    exposure_s: 0.558
    cycle_s: 0.791
  - shifts:
    - [0.0, 0.0]
    - [0.5, 0.5]
    brackets: [8.0]
    exposures: 2
    exposure_s: 0.558
    cycle_s: 0.791
  - shifts:
    - [0.0, 0.0]
    - [0.5, 0.5]
    brackets: [8.0]
    exposures: 2
    exposure_s: 0.558
    cycle_s: 0.791
  - shifts:
    - [0.0, 0.0]
    - [0.5, 0.5]
    brackets: [8.0]
    exposures: 2
    exposure_s: 0.558
    cycle_s: 0.791
  - shifts:
    - [0.0, 0.0]
    - [0.5, 0.5]
    brackets: [8.0]
    exposures: 2
    exposure_s: 0.558
    cycle_s: 0.791
  - shifts:
    - [0.0, 0.0]
    - [0.5, 0.5]
    brackets: [8.0]
    exposures: 2
    exposure_s: 0.558
    cycle_s: 0.791
  - shifts:
    - [0.0, 0.0]
    - [0.5, 0.5]
    brackets: [8.0]
    exposures: 2
    exposure_s: 0.558
    cycle_s: 0.791
  - shifts:
    - [0.0, 0.0]
    - [0.5, 0.5]
    brackets: [8.0]
    exposures: 2
    exposure_s: 0.558
    cycle_s: 0.791
  - shifts:
    - [0.0, 0.0]
    - [0.5, 0.5]
    brackets: [8.0]
    exposures: 2
    exposure_s: 0.558
    cycle_s: 0.791
  - shifts:
    - [0.0, 0.0]
    - [0.5, 0.5]
    brackets: [8.0]
    exposures: 2
    exposure_s: 0.558
    cycle_s: 0.791
  - shifts:
    - [0.0, 0.0]
    - [0.5, 0.5]
    brackets: [8.0]
    exposures: 2
    exposure_s: 0.558
    cycle_s: 0.791
  - shifts:
    - [0.0, 0.0]
    - [0.5, 0.5]
    brackets: [8.0]
    exposures: 2
    exposure_s: 0.558
    cycle_s: 0.791
  - shifts:
    - [0.0, 0.0]
    - [0.5, 0.5]
    brackets: [8.0]
    exposures: 2
    exposure_s: 0.558
    cycle_s: 0.791
  - shifts:
    - [0.0, 0.0]
    - [0.5, 0.5]
    brackets: [8.0]
    exposures: 2
    exposure_s: 0.558
    cycle_s: 0.791
  - shifts:
    - [0.0, 0.0]
    - [0.5, 0.5]
    brackets: [8.0]
    exposures: 2
    exposure_s: 0.558
    cycle_s: 0.791
  - shifts:
    - [0.0, 0.0]
    - [0.5, 0.5]
    brackets: [8.0]
    exposures: 2
    exposure_s: 0.558
    cycle_s: 0.791
