"""Learning environments on the batch engine: Gymnasium and PettingZoo views of a scenario."""
