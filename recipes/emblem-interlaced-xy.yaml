# Planned by `cell plan` for builtin:emblem (metal interlaced-xy 0.6 mm x 20; study docs/study/cell-geometry, detect_dn 6).
# Captures are in the order the robot takes them; docs/planning.md explains the method.
schema: cell-recipe/1
id: 13998
name: emblem-interlaced-xy
version: 6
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
- yaw_deg: 10.0
  pitch_deg: -10.0
  standoff_mm: 300.0
  roi: {x_px: 496, y_px: 352, width_px: 1424, height_px: 1320}
- yaw_deg: 10.0
  pitch_deg: -10.0
  standoff_mm: 300.0
  roi: {x_px: 496, y_px: 352, width_px: 1424, height_px: 1320}
  pattern_shift: {x: 0.5, y: 0.5}
- yaw_deg: 40.0
  pitch_deg: -30.0
  standoff_mm: 300.0
  roi: {x_px: 776, y_px: 528, width_px: 952, height_px: 1088}
- yaw_deg: 40.0
  pitch_deg: -30.0
  standoff_mm: 300.0
  roi: {x_px: 776, y_px: 528, width_px: 952, height_px: 1088}
  pattern_shift: {x: 0.5, y: 0.5}
- yaw_deg: 0.0
  pitch_deg: -40.0
  standoff_mm: 300.0
  roi: {x_px: 608, y_px: 616, width_px: 1136, height_px: 728}
- yaw_deg: 0.0
  pitch_deg: -40.0
  standoff_mm: 300.0
  roi: {x_px: 608, y_px: 616, width_px: 1136, height_px: 728}
  pattern_shift: {x: 0.5, y: 0.5}
- yaw_deg: 0.0
  pitch_deg: -20.0
  standoff_mm: 300.0
  roi: {x_px: 544, y_px: 304, width_px: 1032, height_px: 1440}
- yaw_deg: 0.0
  pitch_deg: -20.0
  standoff_mm: 300.0
  roi: {x_px: 544, y_px: 304, width_px: 1032, height_px: 1440}
  pattern_shift: {x: 0.5, y: 0.5}
- yaw_deg: -40.0
  pitch_deg: -20.0
  standoff_mm: 300.0
  roi: {x_px: 816, y_px: 416, width_px: 744, height_px: 1120}
- yaw_deg: -40.0
  pitch_deg: -20.0
  standoff_mm: 300.0
  roi: {x_px: 816, y_px: 416, width_px: 744, height_px: 1120}
  pattern_shift: {x: 0.5, y: 0.5}
- yaw_deg: -40.0
  pitch_deg: -70.0
  standoff_mm: 300.0
  roi: {x_px: 976, y_px: 624, width_px: 568, height_px: 624}
- yaw_deg: -40.0
  pitch_deg: -70.0
  standoff_mm: 300.0
  roi: {x_px: 976, y_px: 624, width_px: 568, height_px: 624}
  pattern_shift: {x: 0.5, y: 0.5}
- yaw_deg: -70.0
  pitch_deg: -40.0
  standoff_mm: 300.0
  roi: {x_px: 736, y_px: 744, width_px: 712, height_px: 512}
- yaw_deg: -70.0
  pitch_deg: -40.0
  standoff_mm: 300.0
  roi: {x_px: 736, y_px: 744, width_px: 712, height_px: 512}
  pattern_shift: {x: 0.5, y: 0.5}
- yaw_deg: 40.0
  pitch_deg: 20.0
  standoff_mm: 300.0
  roi: {x_px: 760, y_px: 528, width_px: 1008, height_px: 1088}
- yaw_deg: 40.0
  pitch_deg: 20.0
  standoff_mm: 300.0
  roi: {x_px: 760, y_px: 528, width_px: 1008, height_px: 1088}
  pattern_shift: {x: 0.5, y: 0.5}
- yaw_deg: -30.0
  pitch_deg: 10.0
  standoff_mm: 300.0
  roi: {x_px: 704, y_px: 352, width_px: 1112, height_px: 1256}
- yaw_deg: -30.0
  pitch_deg: 10.0
  standoff_mm: 300.0
  roi: {x_px: 704, y_px: 352, width_px: 1112, height_px: 1256}
  pattern_shift: {x: 0.5, y: 0.5}
- yaw_deg: 0.0
  pitch_deg: 10.0
  standoff_mm: 300.0
  roi: {x_px: 784, y_px: 304, width_px: 1136, height_px: 1440}
- yaw_deg: 0.0
  pitch_deg: 10.0
  standoff_mm: 300.0
  roi: {x_px: 784, y_px: 304, width_px: 1136, height_px: 1440}
  pattern_shift: {x: 0.5, y: 0.5}
- yaw_deg: -70.0
  pitch_deg: 50.0
  standoff_mm: 300.0
  roi: {x_px: 944, y_px: 784, width_px: 656, height_px: 440}
- yaw_deg: -70.0
  pitch_deg: 50.0
  standoff_mm: 300.0
  roi: {x_px: 944, y_px: 784, width_px: 656, height_px: 440}
  pattern_shift: {x: 0.5, y: 0.5}
- yaw_deg: 0.0
  pitch_deg: 50.0
  standoff_mm: 300.0
  roi: {x_px: 1120, y_px: 616, width_px: 624, height_px: 616}
- yaw_deg: 0.0
  pitch_deg: 50.0
  standoff_mm: 300.0
  roi: {x_px: 1120, y_px: 616, width_px: 624, height_px: 616}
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
  v2 (2026-12-15): captures planned with the cell's own geometry, exposure and band: the study
  subset docs/study/cell-geometry/ renders the metal under 0.6 mm interlaced-xy with the light
  on the camera's side too (the projector rides 60 mm beside the camera) at this recipe's
  41.7 ms exposure, and a face counts as inspected where 80 % of a defect's pixels change by at
  least 6 DN, the compare's band floor (plan.detect_dn). 14 captures inspect 1,797 mm² (33.5 %)
  of 5,358 mm². v1 looked faces up at the opposite-side angle of the paper's study at its 10 ms
  exposure and 1 DN, which credited faces where a defect changes pixels by less than the band.
  0.6 mm regions (9 px at 15 px/mm): a 1.5 px pattern turns the placement's sub-pixel motion
  into a variation band wider than the defects' signal (docs/shift.md).
  Exposure 41.7 ms: the metal's diffuse reflection ((1 - s) x albedo = 0.15 of a white's)
  under full light at normal incidence at 50 % of full scale (4.17 x the study's exposure).
  local_shift_px 2: 3 sigma of the 0.05 mm placement at 15 px/mm. envelope: the bands hold the
  taught range, so a glint that some taught placements show is not a defect (teach over the
  placement tolerance: cell line --teach-design tolerance).
  v3: bands var 7 sigma, no 3 x 3 edge dilation (edge_px 0): taught over the tolerance, the
  standard deviation already holds the edges' motion, and the dilation blinded the dark band at
  every pattern edge (offline on the v2 shift's store, 40 spread taught: found 75 -> 84 of 85
  defective parts, good rejected 0 -> 1 of 75; two 100-part shifts on fresh seeds: 91 of 95
  found, 3 of 105 good rejected; docs/shift.md).
  v4: local_shift_px 1. Three of the four v3 escapes were dark blobs of a crack or colour
  defect that a 2 px shift of the golden bands "explained" (a shift into a dark square of the
  pattern drops the dark band to 0 there); registration leaves far less local motion than the
  placement's 3 sigma. Offline on both v3 stores (their own teach): found 91 -> 94 of 95, good
  rejected 3 of 105 either way. Taught over +-3 sigma (cell line --teach-span, default 3) from
  60 parts. Validated, 200 parts on a fresh seed (9): 100 of 103 found, 1 of 97 good rejected;
  the three escapes show in no capture beyond the bands even at the nominal placement
  (scripts/escape_audit.py; docs/shift.md).
  v5: the covered area is confirmed on the mesh before a shift (plan.audit): on every face the
  planner claims, a colour, a crack and a crater of 0.45 mm (the smallest a shift seeds) at a
  random point and direction, rendered at the nominal placement from every capture and judged
  against a 60-part +-3 sigma teach (runs/s4-shift200-v4/golden); a face stays where all
  three show, in each of 3 rounds of fresh samples (scripts/coverage_audit.py, seed 2027).
  1,226 of 1,848 faces stay: 1,234 of 1,797 mm² (23.0 % of the inspectable 5,358 mm²; the
  planner's 33.5 % above). Shown rates in the third round (on the faces two rounds kept, the
  estimate for 0.45 mm defects there): crater 99.0 %, crack 92.2 %, colour 97.5 %.
  Validated, 200 parts on a fresh seed (10), defects seeded on the audited faces only: 102 of
  105 found (97.1 %, as v4), 1 of 95 good rejected (a placement tail). Two escapes show in no
  capture even at the nominal placement; under the pattern rolled by half a region they change a
  capture by 100-225 DN (scripts/pattern_phase.py): the pattern's phase, not the face, decides.
  v6: every capture is taken twice at its pose, the second time with the pattern shifted half a
  region in x and y (pattern_shift; docs/decisions/0003-second-pattern-phase.md): 28 exposures,
  14 moves. The covered area is v5's audited faces, unchanged (the audit ran with one phase).
  Validated, 200 parts on a fresh seed (11): 104 of 104 found, 0 of 96 good rejected, mean
  cycle 19.5 s (v5 12.8 s). On that seed the unshifted exposures alone also found all 104
  (scripts/phase_split.py); v5's two escapes that no unshifted capture shows at the nominal
  placement are shown by shifted ones against this teach (docs/shift.md).
golden: {path: golden/emblem-interlaced-xy}
plan:
  tool: cell plan
  px_per_mm: 15.0
  chi: 0.8
  detect_dn: 6
  study: docs/study/cell-geometry/success.csv.gz
  study_sha256_16: 84a756afdd41a04d
  study_map: metal interlaced-xy 0.6 mm x 20
  defects: [colour, crack, crater]
  aggregate: mean
  coverage_pct: 33.5297
  inspectable_mm2: 5358.36
  optimum_captures: 14
  greedy_captures: 14
  tour_s: 40.765
  travel_model: robot twin moveJ
  phases: 2
  audit:
    faces: recipes/emblem-interlaced-xy.audit.json
    tool: cell diag coverage-audit  # written by scripts/coverage_audit.py, now this command
    size_mm: 0.45
    rounds: 3
    seed: 2027
    golden_sha256_16: 946013ee70168f6d
    confirmed_mm2: 1233.86
    confirmed_pct: 23.03
