"""`gipgraph train`: fit the pose estimator on synthesised sequences, with checkpoints.

Deterministic per seed (numpy and torch generators seeded from it), resumable (the checkpoint
holds model, optimiser, scheduler, step and generator states), and a held-out validation split
(scenes of other seeds). Learning rate 1e-3 decayed by 0.33 three times over the run (the
paper: every 20 epochs).
"""

from __future__ import annotations

import logging
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np


@dataclass(frozen=True)
class TrainConfig:
    steps: int = 2000
    batch: int = 16
    window: int = 200
    lr: float = 1e-3
    train_scenes: int = 40
    val_scenes: int = 6
    scene_s: float = 30.0
    seed: int = 0
    checkpoint_every: int = 250
    repertoire: str = "full"  # procedural repertoire of the training scenes (motion.procedural)
    clips: str = ""  # folder of real AMASS-style clips; its VALIDATION_CLIPS are never trained on
    clip_variants: int = 8  # augmented copies of each training clip (net.data.augmented)
    mount: bool = True  # random sensor-to-bone placement per person (net.data.MOUNT_ROT_DEG, MOUNT_OFFSET_M)
    mirror_tta: bool = True  # inference averages each input with its mirror image (net/mirror.py)
    # Noise presets (configs/noise/) of the sensors, one drawn per scene and clip copy: the network
    # sees clean and noisy inputs in these proportions
    noises: tuple[str, ...] = ("clean", "gipdb", "gipdb")


log = logging.getLogger(__name__)

SSM_PARAMETERS = ("log_dt", "log_A_real", "A_imag")  # S4D's state matrix and step


def parameter_groups(model, lr: float) -> list[dict]:
    """AdamW groups as the S4 recipe has them: the SSMs' state matrices and steps (`log_dt`,
    `A`) without weight decay and at most 1e-3 learning rate, everything else as given."""
    ssm = [p for n, p in model.named_parameters() if n.rsplit(".", 1)[-1] in SSM_PARAMETERS]
    rest = [p for n, p in model.named_parameters() if n.rsplit(".", 1)[-1] not in SSM_PARAMETERS]
    return [{"params": rest}, {"params": ssm, "weight_decay": 0.0, "lr": min(lr, 1e-3)}]


def _batch(seqs, cfg: TrainConfig, rng: np.random.Generator):
    import torch

    xs, ys = [], {k: [] for k in seqs[0].y}
    for _ in range(cfg.batch):
        s = seqs[rng.integers(len(seqs))]
        start = rng.integers(0, max(1, len(s.x) - cfg.window))
        xs.append(s.x[start:start + cfg.window])
        for k in ys:
            ys[k].append(s.y[k][start:start + cfg.window])
    return torch.as_tensor(np.stack(xs)), {k: torch.as_tensor(np.stack(v)) for k, v in ys.items()}


def mean_pose(seqs) -> np.ndarray:
    """(24, 3, 3) chordal mean of the training local rotations: the 'mean pose' baseline."""
    m = sum(s.local.sum(axis=0) for s in seqs) / sum(len(s.local) for s in seqs)
    u, _, vt = np.linalg.svd(m)  # nearest rotation to the mean matrix, per joint
    fix = np.ones((len(m), 3))
    fix[:, 2] = np.sign(np.linalg.det(u @ vt))
    return (u * fix[:, None, :]) @ vt


def sigma_scales(model, seqs, window: int | None, mirror: bool = False) -> dict[str, float]:
    """Temperature of the predicted sigmas on held-out sequences, run as inference runs them
    (windows of the training length, mirror-averaged with `mirror`): RMS of error / sigma, per
    quantity. Multiplying the sigmas by it makes them calibrated on that data (1 when they
    already are)."""
    from gipgraph.net.infer import estimate

    model.eval()
    sums = {"off": [0.0, 0], "vel": [0.0, 0]}
    for s in seqs:
        out = estimate(model, s.x[None], window, mirror)
        for k, mu, logvar in (("off", out.off, out.off_logvar), ("vel", out.vel, out.vel_logvar)):
            z2 = (mu[0] - s.y[k]) ** 2 / np.exp(logvar[0])
            sums[k][0] += float(z2.sum())
            sums[k][1] += z2.size
    model.train()
    return {k: float(np.sqrt(total / max(count, 1))) for k, (total, count) in sums.items()}


def training_data(cfg: TrainConfig, body, amass: str | None = None) -> tuple[list, list, list]:
    """(train, validation, real validation) sequences of a run.

    Train: procedural scenes of `cfg.repertoire` plus augmented copies of the training clips,
    sensors mounted at random (`cfg.mount`); or, with `amass`, that folder's files instead.
    Validation (the curve, and the sigma temperature): procedural scenes of other seeds plus
    other augmented copies of the training clips. Real validation: the VALIDATION_CLIPS as
    recorded, for the reported curve only (nothing is selected or calibrated on it).
    """
    from gipgraph.motion.clips import split_clips
    from gipgraph.net.data import amass_sequences, clip_sequences, procedural_sequences, sequences_from_motions

    noises = tuple(cfg.noises)
    train = amass_sequences(amass, cfg.seed, body, noises=noises) if amass else \
        procedural_sequences(cfg.train_scenes, cfg.seed, cfg.scene_s, body, cfg.repertoire, cfg.mount, noises=noises)
    val = procedural_sequences(cfg.val_scenes, cfg.seed + 10_000, cfg.scene_s, body, cfg.repertoire, cfg.mount,
                               noises=noises)
    real_val: list = []
    if cfg.clips:
        from gipgraph.motion import load_amass
        from gipgraph.motion.augment import extend_to

        fit, held = split_clips(cfg.clips)
        if not amass:
            train += clip_sequences(fit, cfg.clip_variants, cfg.seed, body, cfg.mount, noises=noises)
        val += clip_sequences(fit, 1, cfg.seed + 10_000, body, cfg.mount, noises=noises)
        for i, f in enumerate(held):
            m = load_amass(f)
            real_val += sequences_from_motions([extend_to(m, cfg.window + 1)], cfg.seed + 20_000 + i, body,
                                               noises=noises)
    return train, val, real_val


def recalibrate(path: str) -> dict[str, float]:
    """Recompute a checkpoint's `sigma_scale` on its own validation split (the scenes training
    validated on) and write it back, atomically. Returns the new scales."""
    from gipgraph.body import load_body_model
    from gipgraph.net.checkpoint import save_checkpoint
    from gipgraph.net.infer import read_estimator

    model, ck = read_estimator(path)
    cfg = TrainConfig(**ck["train_config"])
    _, val_seqs, _ = training_data(cfg, load_body_model())
    ck["sigma_scale"] = sigma_scales(model, val_seqs, cfg.window, cfg.mirror_tta)
    save_checkpoint(ck, path)
    return ck["sigma_scale"]


def _validate(model, seqs, cfg: TrainConfig) -> float:
    import torch

    from gipgraph.net.model import loss_terms

    model.eval()
    rng = np.random.default_rng(12345)  # the same validation windows every time
    with torch.no_grad():
        x, y = _batch(seqs, TrainConfig(batch=32, window=cfg.window), rng)
        val = float(sum(loss_terms(model(x), y).values()))
    model.train()
    return val


def train(out: str, cfg: TrainConfig, net_cfg=None, amass: str | None = None, resume: bool = False) -> dict:
    """Train and write checkpoints to `out` (atomically). Returns the loss history."""
    import torch

    from gipgraph.body import load_body_model
    from gipgraph.net.checkpoint import load_checkpoint, save_checkpoint
    from gipgraph.net.model import NetConfig, PoseEstimator, loss_terms

    torch.manual_seed(cfg.seed)
    body = load_body_model()
    t0 = time.perf_counter()
    train_seqs, val_seqs, real_val = training_data(cfg, body, amass)
    data_s = time.perf_counter() - t0
    net_cfg = net_cfg or NetConfig()
    model = PoseEstimator(net_cfg)
    opt = torch.optim.AdamW(parameter_groups(model, cfg.lr), lr=cfg.lr, weight_decay=1e-4)
    sched = torch.optim.lr_scheduler.StepLR(opt, step_size=max(1, cfg.steps // 4), gamma=0.33)
    rng = np.random.default_rng(cfg.seed)
    history = {"step": [], "train": [], "val": [], "val_real": [], "data_s": data_s, "train_s": 0.0}
    start = 0
    if resume and Path(out).is_file():
        from gipgraph.net.checkpoint import WeightsError

        ck = load_checkpoint(out)
        model.load_state_dict(ck["model"])
        try:
            opt.load_state_dict(ck["opt"])
        except ValueError:
            raise WeightsError(f"{out}: opt: an optimiser state of another layout (one parameter group: "
                               "before the SSM group); train a new checkpoint instead of --resume") from None
        sched.load_state_dict(ck["sched"])
        rng.bit_generator.state, start, history = ck["rng"], ck["step"], ck["history"]
        torch.set_rng_state(ck["torch_rng"])
    mean = mean_pose(train_seqs)
    from gipgraph.runtime import progress

    bar = progress(range(start, cfg.steps), desc="train", initial=start, total=cfg.steps, delay=0.0, leave=True)
    t1, running = time.perf_counter(), None
    for step in bar:
        x, y = _batch(train_seqs, cfg, rng)
        terms = loss_terms(model(x), y)
        loss = sum(terms.values())
        opt.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), 1.0)
        opt.step()
        sched.step()
        value = float(loss.detach())
        running = value if running is None else 0.95 * running + 0.05 * value
        bar.set_postfix(loss=f"{running:.3f}", rot=f"{float(terms['rot'].detach()):.3f}")
        if (step + 1) % cfg.checkpoint_every == 0 or step + 1 == cfg.steps:
            history["step"].append(step + 1)
            history["train"].append(running)
            history["val"].append(_validate(model, val_seqs, cfg))
            history.setdefault("val_real", []).append(_validate(model, real_val, cfg) if real_val else None)
            history["train_s"] += time.perf_counter() - t1
            t1 = time.perf_counter()
            ck = {"model": model.state_dict(), "opt": opt.state_dict(), "sched": sched.state_dict(), "step": step + 1,
                  "rng": rng.bit_generator.state, "torch_rng": torch.get_rng_state(), "history": history,
                  "net_config": asdict(net_cfg), "train_config": asdict(cfg), "mean_pose": mean,
                  "sigma_scale": sigma_scales(model, val_seqs, cfg.window, cfg.mirror_tta),
                  "data": f"amass:{amass}" if amass else _describe(cfg, len(train_seqs))}
            save_checkpoint(ck, out)
            # the progress bar is off where stderr is no terminal (a log file, CI): this line shows the run is alive
            log.info("%s: step %d of %d, train loss %.3f, val loss %.3f, %.0f s", out, step + 1, cfg.steps, running,
                     history["val"][-1], history["train_s"])
    return history


def _describe(cfg: TrainConfig, n_seqs: int) -> str:
    text = f"procedural ({cfg.repertoire}): {cfg.train_scenes}x{cfg.scene_s:g}s x2 people, seed {cfg.seed}"
    if cfg.clips:
        text += f"; clips of {cfg.clips} but its validation clips, {cfg.clip_variants} augmented copies each"
    return text + f"; noise {'/'.join(cfg.noises)}; {n_seqs} sequences"


RELEASE_KEYS = ("model", "net_config", "train_config", "mean_pose", "history", "data", "step", "sigma_scale")


def export_weights(checkpoint: str, out: str) -> None:
    """Copy of a checkpoint without optimiser and generator state: what ships in the package."""
    from gipgraph.net.checkpoint import load_checkpoint, save_checkpoint

    ck = load_checkpoint(checkpoint)
    save_checkpoint({k: ck[k] for k in RELEASE_KEYS if k in ck}, out)
