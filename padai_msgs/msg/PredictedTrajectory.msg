# One predicted future of one observed agent, with its probability in [0, 1]; the
# probabilities of one agent's predictions sum to 1.
#
# The predicted states are five parallel flat arrays of equal length (at least 2), in time
# order: sim time [s] of each state as float64 (the predictor's own numbers, so nothing is
# rounded), position [m] and heading [rad] in the frame of the PredictionArray's header, speed
# [m/s]. Flat arrays, not TrajectoryPoint[], for the reason VisibleRegion gives.

uint32 agent_id
float64 probability
float64[] t_s
float64[] x_m
float64[] y_m
float64[] yaw_rad
float64[] speed_mps
