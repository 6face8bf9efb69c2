# One predicted future of one observed agent, with its probability in [0, 1]; the
# probabilities of one agent's predictions sum to 1.

uint32 agent_id
float64 probability
TrajectoryPoint[] points
