# The paper, calibrated (vdscsm reproduce: paper_calibration,
# analysis/paper_calibration.py): what the paper's numbers pin, and nothing more.
# The load test's peak currents, 109 mA (32 mm, 200 g) and 175 mA (58 mm, 1000 g),
# the end held horizontal, pin the current per newton of cable tension,
# r_s / (N eta k_t), as a whole. It is carried here as an effective torque
# constant, a lumped factor and not the motor's (the DCX22S 24 V winding has
# 18.4 mNm/A; a 1.65 mm spool would also do, but the station's drives are tuned
# at 6 mm): 18.4 mNm/A assumed -> 66.98 mNm/A.
# Their ratio, the 5 mm rise, the apertures and Fig. 19 pin nothing: every other
# parameter keeps its assumed value (docs/calibration.md, The paper, calibrated).
cable_motor:
  torque_constant_N_m_per_A: 0.0669826
