"""Where the observed agents will go: the constant-velocity predictor (`predictor`), the learned
predictor (`learned`) and the agent-frame features both it and its training data use
(`features`)."""
