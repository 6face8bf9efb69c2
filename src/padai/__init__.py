"""Pad-AI core: occlusion-aware decision-making, ROS-free.

Simulator, visibility, motion primitives, RSS and the safety interaction mechanism, planners,
the learned policy and predictor, evaluation. See the README for a tour.
"""
