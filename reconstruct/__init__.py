"""SVBRDF reconstruction: procedural data, the network, losses, training and inference."""

from .model import ReconstructionModel, load_model

__all__ = ["ReconstructionModel", "load_model"]
