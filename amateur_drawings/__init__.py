"""amateur-drawings: the core package (data model, I/O, synthetic data, segmentation, configs).

Nothing here imports ``training``, ``eval`` or ``filtering``; importing this package does not import torch.
"""

__version__ = "0.1.0"
