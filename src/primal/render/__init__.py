"""Headless rendering of motions to H.264 videos (pyrender + imageio-ffmpeg); see docs/render.md."""
from primal.render.gl import RenderBackendError
from primal.render.renderer import RenderInputError, RenderSettings, render_pair, render_video

__all__ = ["RenderBackendError", "RenderInputError", "RenderSettings", "render_pair", "render_video"]
