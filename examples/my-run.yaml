# A simulated run: bend the two segments in opposite directions and open the units a
# little, with the default 200 g hung at the end (station.payload_kg).
#   vdscsm simulate --scenario examples/my-run.yaml
#   vdscsm simulate --scenario examples/my-run.yaml --meshcat   # live, at real time
# Only the keys given here change; the rest are the built-in prototype (vdscsm params).
simulation:
  duration_s: 3.0                          # simulated time [s]
  segment_targets_rad: [0.1, 0.0, -0.1, 0.0]  # [phi_1, psi_1, phi_2, psi_2] of the segments
  radius_target_m: [0.042]                 # drive the screw from unit.radius_m (40 mm) to 42 mm
