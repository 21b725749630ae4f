"""Readers and writers of dataset formats (KITTI, NYU, Omni3D, SUN RGB-D)."""
