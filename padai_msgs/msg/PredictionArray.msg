# Predictions for all observed agents, made at header.stamp (time_from_start counts from it).

std_msgs/Header header
PredictedTrajectory[] predictions
