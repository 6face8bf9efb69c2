# Predictions for all observed agents, made at header.stamp.

std_msgs/Header header
PredictedTrajectory[] predictions
