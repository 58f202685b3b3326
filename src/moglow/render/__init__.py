"""render: motions to MP4 videos with sound, and the paper's figures (PNG)."""

from moglow.render.video import render_files, render_video

__all__ = ["render_files", "render_video"]
