# An identification experiment for `vdscsm calibrate` (docs/calibration.md): the arm held
# at rest after every move, so that the end of each step is a settled equilibrium, with
# bends both ways, radius steps and loads hung and taken off. The same file runs on the
# prototype (`vdscsm lab --scenario examples/identification.yaml --arm --log run1`, the
# operator hanging the masses it names) and dry (`--dry-run`). 60 s.
station: {control_target: segment_bends}
lab:
  steps:
  - {duration_s: 3.0, payload_kg: [0.0]}
  - {duration_s: 3.0, segment_targets_rad: [0.08, 0.0, 0.08, 0.0]}
  - {duration_s: 3.0, segment_targets_rad: [-0.08, 0.0, -0.08, 0.0]}
  - {duration_s: 3.0, segment_targets_rad: [0.0, 0.08, 0.0, -0.08]}
  - {duration_s: 3.0, segment_targets_rad: [0.0, 0.0, 0.0, 0.0], payload_kg: [0.2]}
  - {duration_s: 3.0, payload_kg: [0.5]}
  - {duration_s: 3.0, segment_targets_rad: [0.06, 0.0, -0.06, 0.0]}
  - {duration_s: 5.0, radius_m: [0.032], segment_targets_rad: [0.0, 0.0, 0.0, 0.0]}
  - {duration_s: 3.0, payload_kg: [0.2]}
  - {duration_s: 3.0, segment_targets_rad: [0.06, 0.04, 0.06, 0.04]}
  - {duration_s: 10.0, radius_m: [0.046], segment_targets_rad: [0.0, 0.0, 0.0, 0.0]}
  - {duration_s: 3.0, payload_kg: [1.0]}
  - {duration_s: 3.0, segment_targets_rad: [-0.06, 0.0, -0.06, 0.0]}
  - {duration_s: 3.0, segment_targets_rad: [0.0, 0.0, 0.0, 0.0], payload_kg: [0.5]}
  - {duration_s: 5.0, radius_m: [0.040], payload_kg: [0.0]}
  - {duration_s: 4.0, segment_targets_rad: [0.0, -0.08, 0.0, 0.08]}
