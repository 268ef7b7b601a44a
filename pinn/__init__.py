"""Physics-informed neural network for the feedback (HJI) Nash values of swarm games."""
