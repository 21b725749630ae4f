"""Drawing helpers for looking at an augmentation: projected cuboids (near-plane clipped),
depth colour maps, letterboxed grids and GIF/MP4 writers. Needs only numpy and OpenCV
(plus imageio or Pillow for GIFs, imageio-ffmpeg for MP4)."""
from .anim import write_gif, write_mp4
from .draw import (BOX_COLORS, IDENTITY, PAD_COLOR, apply_view, clip_segments_near, colorize, colorize_depth,
                   draw_cuboids, draw_points, draw_segments, mask_image, put_text, shade_invalid)
from .layout import fit, grid, shift_view

__all__ = ["BOX_COLORS", "IDENTITY", "PAD_COLOR", "apply_view", "clip_segments_near", "colorize", "colorize_depth",
           "draw_cuboids", "draw_points", "draw_segments", "fit", "grid", "mask_image", "put_text", "shade_invalid",
           "shift_view", "write_gif", "write_mp4"]
