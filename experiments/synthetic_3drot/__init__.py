"""The synthetic 3DRot experiment: exact numpy renders of indoor rooms, a physical check, and paired
none / 2DRot / 3DRot training runs for depth and one 3D box (docs/experiments.md).

Run from the repository root: ``python -m experiments.synthetic_3drot --task depth --seeds 0,1,2 --jobs 2``.
"""
