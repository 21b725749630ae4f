"""Warp backends: OpenCV on CPU (``opencv``) and batched torch (``camrot.torch``)."""
