"""Framework adapters, one module per framework or data format.

- :mod:`camrot.adapters.omni3d`: Omni3D / Cube R-CNN records (plain, no detectron2 needed).
- :mod:`camrot.adapters.detectron2`: optional detectron2 Augmentation / Transform wrappers.
- :mod:`camrot.adapters.depth`: mmseg-style monocular-depth pipelines (Monocular-Depth-Estimation-Toolbox).

Nothing here imports an optional framework at package import time; each module imports its
framework itself, and only when it is installed.
"""
