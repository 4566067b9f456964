"""gipgraph: multi-person motion capture from body-worn IMUs and UWB ranges, fused in a factor graph."""

__version__ = "0.1.0"
