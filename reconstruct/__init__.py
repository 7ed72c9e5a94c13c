"""SVBRDF reconstruction: procedural data, the network, losses, training and inference."""
