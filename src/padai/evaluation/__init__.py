"""Planners scored in the simulator: one episode (`rollout`) and the evaluation harness with its
JSON results (`evaluate`)."""
