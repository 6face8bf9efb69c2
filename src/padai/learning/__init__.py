"""Learning from interaction: the gymnasium environment (`env`), PPO (`ppo`, `train`,
`train_log`, `run_folder`), the scripted teacher (`teacher`), and the learned predictor's data
and training (`prediction_data`, `predictor_training`)."""
