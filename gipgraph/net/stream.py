"""The estimator frame by frame, as `infer.predict` runs it in windows offline.

Offline, window k reads frames [k s, k s + W) and writes its last s of them (window 0 all of
them; W the training window, s = W - W // 2): every frame comes from a pass that started
between W // 2 and W frames before it, never more than the network was trained on. Here two
recurrent lanes (`PoseEstimator.step_block`) carry the same windows: lane k % 2 restarts from a
zero state at frame k s, and frame n is taken from the lane holding the window that writes it.
A block of new frames costs two recurrent passes over it instead of a window's convolution,
and the outputs are those of the windowed pass on the same features (to float precision:
tests/net/test_stream.py).
"""

from __future__ import annotations

import numpy as np

from gipgraph.net.output import NetOutput


class StreamingEstimator:
    """The S4 estimator over P streams (people) advancing together; with `mirror`, each also as
    its mirror image, averaged as `mirror.predict_mirrored` does."""

    def __init__(self, model, people: int, window: int, mirror: bool) -> None:
        self.model, self.people, self.window, self.mirror = model, people, window, mirror
        self.warm = window // 2
        self.stride = window - self.warm
        self.rows = people * (2 if mirror else 1)  # the streams, then their mirror images
        self.states = model.initial_state(2 * self.rows)  # lane 0's rows, then lane 1's
        self.count = 0  # frames so far

    def reset(self, k: int) -> None:
        """Stream k starts again from a zero state in both lanes (a person back after a gap:
        what the lanes carried from before it is not their motion now)."""
        rows = [k, k + self.people] if self.mirror else [k]
        rows = rows + [r + self.rows for r in rows]  # both lanes
        for layers in self.states.values():
            for s in layers:
                s[..., rows] = 0  # the batch is the last axis (S4D.initial_state)

    def step(self, x: np.ndarray) -> NetOutput:
        """x (P, L, 96): every stream's next L frames -> the network outputs (P, L, .) there."""
        out, n = [], x.shape[1]
        i = 0
        while i < n:  # segments that no lane restarts inside
            to_restart = self.stride - self.count % self.stride
            j = min(n, i + to_restart)
            out.append(self._segment(x[:, i:j]))
            i = j
        return NetOutput.combine(lambda *vs: np.concatenate(vs, axis=1), *out)

    def _segment(self, x: np.ndarray) -> NetOutput:
        import torch

        from gipgraph.net.mirror import mirror_average, mirror_inputs

        if self.count % self.stride == 0:  # a window starts: its lane restarts
            lane = (self.count // self.stride) % 2
            for layers in self.states.values():
                for s in layers:
                    s[..., lane * self.rows:(lane + 1) * self.rows] = 0
        feats = np.concatenate([x, mirror_inputs(x)]) if self.mirror else x
        with torch.no_grad():
            both = torch.as_tensor(np.concatenate([feats, feats]), dtype=torch.float32)
            out, self.states = self.model.step_block(both, self.states)
        writer = max((self.count - self.warm) // self.stride, 0) % 2  # the lane whose window writes these
        self.count += x.shape[1]
        picked = out.map(lambda v: v[writer * self.rows:(writer + 1) * self.rows].numpy().astype(np.float64))
        return mirror_average(picked, self.people) if self.mirror else picked
