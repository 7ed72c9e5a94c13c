"""The base layer that both ``ltcrender`` (the renderer) and ``reconstruct`` (data, network,
training, capture) build on: the errors the commands report as one line (:mod:`.errors`) and
atomic file writes (:mod:`.fileio`).

It imports neither ``ltcrender`` nor ``reconstruct`` (nor ``cli``), so either package can use it
without depending on the other; ``tests/test_layers.py`` holds that.
"""
