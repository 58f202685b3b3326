"""Synthesis: checkpoint + speech (+ style curves, + a root path) -> sampled motions, offline
(`Synthesizer.synthesize`, `synthesize_to_dir` for `moglow synthesize`) or streaming
(`Synthesizer.stream`)."""

from moglow.synthesis.root_path import RootPath, read_root_path
from moglow.synthesis.streaming import StreamingSynthesizer
from moglow.synthesis.style import StylePlan, resolve_style
from moglow.synthesis.synthesizer import Generation, Synthesizer, synthesize_to_dir

__all__ = [
    "Generation",
    "RootPath",
    "StreamingSynthesizer",
    "StylePlan",
    "Synthesizer",
    "read_root_path",
    "resolve_style",
    "synthesize_to_dir",
]
