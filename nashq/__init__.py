"""Nash double-DQN baseline for swarm games (the paper's learning baseline)."""
