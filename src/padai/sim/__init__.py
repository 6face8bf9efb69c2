"""The closed loop: the simulator steps the world by dt, follows the ego's trajectory, runs the
ego's perception and judges the outcome (`simulator`)."""
