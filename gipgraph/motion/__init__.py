"""Motion sources: AMASS-style files and the procedural multi-person generator."""

from gipgraph.motion.amass import MotionFileError, load_amass, resample, save_amass
from gipgraph.motion.procedural import generate_scene
from gipgraph.motion.types import Motion

__all__ = ["Motion", "MotionFileError", "generate_scene", "load_amass", "resample", "save_amass"]
