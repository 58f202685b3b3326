"""render: motions to MP4 videos with sound, and the paper's figures (PNG)."""

from moglow.render.figures import control_figure, kinematics_figure, snapshot_figure
from moglow.render.video import render_files, render_video

__all__ = ["control_figure", "kinematics_figure", "render_files", "render_video", "snapshot_figure"]
