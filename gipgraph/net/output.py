"""The estimator's per-frame predictions, by name: what `PoseEstimator` returns (torch tensors)
and what `infer.predict` hands on (numpy float64 arrays), mirrored, averaged, streamed and
finally turned into a PersonPrior (`infer.to_prior`)."""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any, Callable


@dataclass
class NetOutput:
    """Shapes (..., L, C), C in brackets. `off_j` and `off_g` are SSM-J's and the GCN's own
    offsets before they are fused (the training loss scores both); None where nobody needs them."""

    off: Any  # (18) the six sensors' offsets from the root joint, in the pelvis sensor's frame, m
    off_logvar: Any  # (18) their log-variance
    rot: Any  # (138) local rotations of joints 1-23, 6D (the first two columns)
    vel: Any  # (3) root velocity in the pelvis sensor's frame, m/s
    vel_logvar: Any  # (3) its log-variance
    contact: Any  # (2) left / right foot contact logits
    off_j: Any = None
    off_g: Any = None

    def map(self, fn: Callable[[Any], Any]) -> "NetOutput":
        """`fn` of every field (a field that is None stays None)."""
        return NetOutput(**{f.name: None if (v := getattr(self, f.name)) is None else fn(v) for f in fields(self)})

    @staticmethod
    def combine(fn: Callable[..., Any], *outs: "NetOutput") -> "NetOutput":
        """Field by field, fn(of that field of every output), e.g. concatenating them in time
        (None where the first output has None)."""
        return NetOutput(**{f.name: None if getattr(outs[0], f.name) is None else fn(*(getattr(o, f.name) for o in outs))
                            for f in fields(NetOutput)})
