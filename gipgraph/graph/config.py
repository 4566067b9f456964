"""Solver settings: keyframes, factor noise, offset search, optimiser, online tracker.

The dataclasses below are the one source of the defaults, each key commented (and where it was
measured, why it has its value) where it is declared. A solver TOML (`--config`) sets any of
them, the rest keep their defaults; `gipgraph config` prints every key as a solve would use it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from gipgraph.config import load_toml
from gipgraph.factors.noise import HUBER_K
from gipgraph.inertial import INERTIAL_SENSORS

KERNELS = ("none", "huber", "cauchy", "geman_mcclure", "tukey")


@dataclass(frozen=True)
class RangeNoiseConfig:
    sigma: float = 0.1  # m
    kernel: str = "huber"
    k: float = HUBER_K  # kernel parameter, in sigmas

    def __post_init__(self) -> None:
        if self.kernel not in KERNELS:
            raise ValueError(f"kernel {self.kernel!r} not one of {', '.join(KERNELS)}")
        if self.sigma <= 0 or self.k <= 0:
            raise ValueError("sigma and k must be > 0")


@dataclass(frozen=True)
class OffsetSearchConfig:
    window_s: float = 10.0  # seconds of the start used to score candidate offsets
    extent_m: float = 20.0  # half side of the horizontal search square
    coarse_step_m: float = 1.0
    bin_s: float = 0.25  # ranges are reduced to one median per pair and bin before scoring
    refine_top: int = 12  # best coarse candidates refined by local Gauss-Newton
    coarse_max_ranges: int = 1024  # binned ranges (evenly strided) that score the coarse grid
    huber_m: float = 0.3  # robust scale of the score
    track_window_s: float = 5.0  # the start follows the priors' drift, refined once per window (0: off)


@dataclass(frozen=True)
class PriorCheckConfig:
    """Per-person, per-window prior noise scales from the residuals (graph/prior_check.py)."""

    rounds: int = 3  # re-solves with the scaled sigmas (0: off)
    window_s: float = 2.0  # one scale per person, prior kind and window of this length
    max_scale: float = 10.0  # a prior is never trusted less than 1/max_scale of what it says
    # A window is rescaled only where its chi2 exceeds this quantile for its degrees of freedom:
    # 4 oracle people x 30 s re-solved in most scenes without it (graph 1.3 -> 2.4 s) for chance
    # excursions of a few percent above 1.
    significance: float = 0.99
    # ... and only where the scale it asks for reaches min_scale (a window the last solve rescaled
    # takes its estimate whatever the test says): with many ranges a prior that
    # is a little optimistic fails the test and re-solves for nothing (4 oracle people x 30 s,
    # seed 20001: graph 5.0 -> 2.5 s, rel_rmse 4.32 -> 4.33 cm; development scenes, 2 people,
    # seeds 30001-30005, rel_rmse at 1 / 1.5: network 5.33 / 5.31, overconfident oracle 8.04 /
    # 8.12, oracle 4.18 / 4.18, pairs of training clips 8.55 / 8.55 cm)
    min_scale: float = 1.5
    # Divide a window's displacement chi2 by the priors' redundancy (their degrees of freedom
    # less what the solution takes from them, from the roots' covariance) rather than by 3 a
    # prior: what a variance component estimate needs to reach its answer in one round.
    redundancy: bool = True
    # Another round only while the scales still move: it stops once 95 % of the rescaled
    # keyframes' scales changed by less than this fraction. Development scenes, 2 people x 30 s
    # with an overconfident oracle, seeds 30001-30014, mean rel_rmse: 12.93 cm with the check
    # before redundancy, settle and the rescaled windows' own estimates (3 re-solves a scene);
    # 11.99 with all three (1.6 re-solves); without those estimates 11.81 (2.1), without
    # redundancy 13.05 (2.2). The bench's 8 x 120 s oracle: 4.76 cm in 24 s before, 4.72 in 15 s.
    settle: float = 0.25

    def __post_init__(self) -> None:
        if (self.rounds < 0 or self.window_s <= 0 or self.max_scale < 1 or not 0 < self.significance < 1
                or not 1 <= self.min_scale <= self.max_scale or self.settle < 0):
            raise ValueError("prior_check needs rounds >= 0, window_s > 0, max_scale >= 1, significance in (0, 1), "
                             "min_scale in [1, max_scale] and settle >= 0")


@dataclass(frozen=True)
class PoseFitConfig:
    """How each person's pose is fitted to their IMU orientations and same-person ranges before
    the graph (gipgraph/pose_fit.py, whose docstring has the cost); the solver's `[pose]` table."""

    enabled: bool = True
    imu_bones: bool = True  # step 1: the sensor bones take their IMU's rotation
    fit: bool = True  # step 2: the hips and shoulders fitted to the same-person ranges
    range_sigma: float = 0.05  # m, same-person range noise (Huber beyond huber_k sigmas)
    huber_k: float = 1.345
    angle_sigma_deg: float = 30.0  # trust in the guessed global rotation of each fitted joint
    hinge_sigma_deg: float = 5.0  # how far a knee or elbow may turn off its hinge axis
    fit_shape: bool = True  # fit the body shape (SMPL betas, one per person) with the pose
    shape_sigma: float = 1.0  # prior std of each beta (SMPL's shape space has unit variance)
    smooth_sigma_deg: float = 15.0  # deg per sqrt(s): how fast the correction may change
    # L-BFGS iterations per person: the unseen development clips' SIP 11.8 / 13.9 / 15.1 deg at
    # 60 / 30 / 20 (two seeds of kick + spin, without the accelerations' term), for 3.3 / 1.1 /
    # 0.7 s; the term (acc_sigma_m) converges slowly and needs 150. With it, 100 / 120 / 150 / 300
    # (2026-12-24, scripts/pose_fit_dev.py on the development network, gipdb): unseen clips SIP
    # 7.48 / 7.44 / 7.38 / 7.48 deg, rel_rmse 14.02 / 13.77 / 13.66 / 14.30 cm; procedural SIP
    # 2.29 / 2.34 / 2.37 / 2.46, rel_rmse 5.41 / 5.39 / 5.35 / 5.40: a longer fit is no better
    iterations: int = 150
    # L-BFGS's memory (pairs of steps kept; torch's default is 100, whose two-loop recursion
    # over small tensors is many tiny ops a step). Development, 100 / 20: procedural (shipped
    # network, seeds 30001-30004, 2 x 30 s; scripts/pose_fit_dev.py with "";"lbfgs_history=20",
    # graph) SIP 2.41 / 2.40 deg, rel_rmse 5.53 / 5.52 cm; the development network's unseen clips
    # (kick, spin, crawl pairs, seeds 30001-30002) SIP 7.36 / 7.38, rel_rmse 13.64 / 13.61; the
    # 24 development seeds' graph (2 x 20 s) gipdb 7.14 / 7.14, realistic 11.67 / 11.66. The fit
    # of 2 people x 30 s (seeds 30001-30002, three runs each, alternating, alone) 7.83 / 7.00 s.
    lbfgs_history: int = 20
    # The graph's sensor offsets: "fitted" (the fitted pose and shape's sensors, when `fit` runs)
    # or "network" (the prior's own); its offset sigmas stay the prior's either way. Development scenes (a network
    # trained without the clips kick, spin and crawl: pairs of those, seeds 30001-30002; and
    # procedural, seeds 30001-30003), rel_rmse cm network / fitted: 19.46 / 15.38 and 6.25 / 5.87.
    sensor_offsets: str = "fitted"
    # The fitted offsets' sigma as a fraction of the network's (with sensor_offsets "fitted"): the
    # fitted pose places the sensors better than the network's sigmas say. Development scenes (the
    # development network; pairs of its unseen clips and procedural, seeds 30001-30002,
    # scripts/pose_fit_dev.py), offsets inside 1 sigma / rel_rmse cm at 1.0 / 0.8 / 0.65: clips
    # 0.79 / 0.72 / 0.65 and 14.67 / 14.69 / 14.87, procedural 0.93 / 0.87 / 0.79 and 5.83 / 5.79 / 5.76.
    # With the torso fitted (torso_sigma_deg 10; 2026-12-24, the same scripts and scenes, seeds
    # 30001-30002 unseen and 30001-30004 procedural) the fitted offsets are much nearer the truth
    # than that says, at 0.8 / 0.6 / 0.45 / 0.35 / 0.3: unseen clips 0.98 / 0.93 / 0.86 / 0.77 /
    # 0.71 inside 1 sigma, rel_rmse 10.98 / 10.89 / 10.90 / 10.92 / 10.94; procedural 0.96 / 0.87
    # / 0.76 / 0.63 / 0.54, rel_rmse 5.82 / 5.77 / 5.77 / 5.80 / 5.82. The graph barely minds; the
    # sigmas should say what they are (the real-motion issue: 55-80 % inside 1 sigma).
    fitted_offset_sigma: float = 0.35
    # Each bone sensor's mount (its rotation against the bone) estimated from the guessed pose
    # and taken out of its orientation before step 1, with this prior std in deg (0: the
    # orientation is the bone's as it is; pose_fit.estimate_mounts). Off by default: on motion
    # the network does not know it takes the network's own errors for mounts. Development scenes
    # (scripts/pose_fit_dev.py, the development network, seeds 30001-30002), angle error deg /
    # rel_rmse cm at 0 / 5 / 10: sensors misaligned by 10 deg (procedural) 11.48 / 7.54 / 7.47 and
    # 11.18 / 9.71 / 9.80 (the network's own pose 7.72); ideal mounts, procedural 1.46 / 1.56 /
    # 1.57 and 5.83 / 5.79 / 5.79; ideal mounts, unseen clips 5.83 / 8.55 / 10.92 and 14.67 /
    # 15.66 / 17.92. Set it (5) for straps that sit off their bones on everyday motion.
    mount_sigma_deg: float = 0.0
    # Each sensor's shift off the model's sensor point (straps sit a centimetre or two away),
    # constant in its IMU's frame per chunk, fitted after the pose (step 2) with this prior std
    # in m per axis (0: none); the graph's fitted sensor offsets include it. Off by default: on
    # the real validation clips (gipdb noise, ideal straps) it made the pair scenes worse.
    # Development scenes (2 people x 20 s, seeds 30001-30008, the shipped network:
    # scripts/noise_presets.py --set pose.shift_fit_sigma_m=S), rel_rmse cm at 0 / 0.01 / 0.015:
    # gipdb 5.91 / 6.08 / 6.14; gipdb with straps off their points (imu.mount_rot_deg=5,
    # imu.mount_offset_m=0.01) 10.24 / 8.16 / 8.10; realistic 13.11 / 11.67 / 11.60. The
    # development network's unseen clips (scripts/pose_fit_dev.py, pairs of kick, spin, crawl,
    # seeds 30001-30002) at 0 / 0.015: gipdb 14.70 / 14.17, straps off 16.29 / 16.27. At 0.015
    # the evaluation seeds 20001-20010 (2 people x 20 s) gave gipdb 7.08 -> 6.88 and realistic
    # 11.58 -> 11.48; the validation clips' pair scenes (`gipgraph study network --motion`)
    # 12.19 -> 14.02 cm on the mean, four people 8.31 -> 10.53, offsets inside 1 sigma 0.72 ->
    # 0.66. Set it (0.015) for straps that sit off the model's points on familiar motion. All of
    # that was before the accelerations' term (acc_sigma_m); with it (2026-12-24, seeds
    # 30001-30024) 0.01 and 0.015 gave gipdb +0.07 and realistic -0.27 +- 0.20 cm (paired).
    shift_fit_sigma_m: float = 0.0
    # The torso (spine, neck and collars: pose_fit.TORSO) turned in step 2 by one correction per
    # frame, with this prior std in deg and the hips' random walk (0: the network's torso as it
    # is). Development, 2026-12-24 (scripts/pose_fit_dev.py, the development network), at 0 / 5 /
    # 10 / 20: its unseen clips (kick, spin, crawl pairs, seeds 30001-30002, gipdb) SIP 7.38 / 4.14
    # / 3.98 / 4.01 deg, angle 5.37 / 3.71 / 3.39 / 3.37, joints 4.97 / 2.73 / 2.08 / 1.89 cm,
    # graph rel_rmse 13.66 / 12.33 / 10.98 / 10.61 cm; procedural (seeds 30001-30004, 30 s), at 0 /
    # 10 / 20: SIP 2.37 / 1.85 / 1.88, angle 1.30 / 1.53 / 1.66, rel_rmse 5.35 / 5.82 / 5.99. A
    # slower walk for it (20 deg, at 5 / 2 / 1 deg per sqrt(s) against smooth_sigma_deg's 15):
    # unseen 10.94 / 11.37 / 14.51, procedural 5.97 / 5.89 / 5.62. On motion the network knows,
    # its torso is the better one (about 0.5 cm of rel_rmse there); on motion it does not, the
    # fit's, with the accelerations' term (without it, 2026-12-20, the torso fitted to the ranges
    # made the unseen clips worse: docs/realistic_noise.md). The validation clips decided it
    # (`gipgraph study network --motion`, at 10): docs/real_motion.md.
    torso_sigma_deg: float = 10.0
    # deg; > 0: the torso's prior sigma per frame is torso_sigma_deg times min(1, m / torso_gate_deg)
    # (at least pose_fit.TORSO_GATE_FLOOR of it), m the network's misreading there (the mean angle
    # between its sensor bones and their IMUs, over about a second: a few deg on motion it knows,
    # 15-25 on motion it does not), so that the network keeps its torso where it reads the motion
    # right; 0: no gate. Development, 2026-12-24 (scripts/pose_fit_dev.py, the development
    # network; 0 / 6 / 10): unseen clips rel_rmse 10.92 / 10.92 / 10.92 cm (the gate stays open
    # there), procedural (seeds 30001-30004) 5.80 / 5.55 / 5.57, angle 1.53 / 1.27 / 1.20 deg,
    # joints 1.15 / 0.87 / 0.78 cm; the shipped network on development seeds 30001-30024 (2 people
    # x 20 s, paired) at 6: gipdb 7.10 -> 6.81 (-0.29 +- 0.06, 21 of 24 better), realistic 10.96
    # -> 10.95. The validation clips, looked at once: unchanged (docs/real_motion.md).
    torso_gate_deg: float = 6.0
    # The IMUs' accelerations in step 2 (0: off; pose_fit.py's docstring has the term): each bone
    # sensor's free acceleration less the pelvis sensor's, integrated twice over +- acc_lag
    # frames, against the fitted sensors' second difference at that lag, sigma acc_sigma_m per
    # axis (Huber at huber_k). With the true sensors that residual is 4-8 mm rms at lag 12 under
    # gipdb and realistic noise, against 22-42 mm for the fitted pose without the term
    # (development seeds). It needs more iterations (L-BFGS converges slowly on it: `iterations`
    # 150). Without it the fit's offsets are bent by the same-person ranges' through-body excess,
    # a bend that happens to offset part of the between-person ranges' own excess; the term
    # straightens them (docs/realistic_noise.md, its last sections). Development figures without /
    # with it (0 and 60 iterations against 0.005 and 150), network prior, graph rel_rmse cm:
    # procedural 2 x 20 s, seeds 30001-30024 (scripts/noise_presets.py) gipdb 6.94 / 6.96 (paired
    # +0.02 +- 0.18 se, 9 of 24 better), realistic 14.00 / 12.67 (-1.33 +- 0.48, 19 of 24); the
    # development network's unseen clips (kick, spin, crawl pairs, seeds 30001-30002,
    # scripts/pose_fit_dev.py) gipdb 14.67 / 13.23, realistic 20.10 / 18.64, SIP error 10.21 /
    # 7.36 deg (gipdb). The fit takes about three times as long: 2 people x 30 s, 2.5 -> 7.1-8.4 s
    # (seeds 30001, 30002, alone on this machine).
    acc_sigma_m: float = 0.005
    acc_lag: int = 12
    # How the accelerations were made: as second differences of positions over +- acc_smooth
    # frames, which smooths them (pose_fit's docstring). 4: IMU data synthesised from motion
    # capture the way PIP, UIP and `gipgraph simulate` make it (60 Hz); 1: an accelerometer's own
    # readings, taken as instantaneous. Procedural scenes, the shipped network, seeds 30001-30004,
    # 2 x 30 s (scripts/pose_fit_dev.py), 1 / 4: SIP 2.60 / 2.41 deg, joints 0.94 / 0.89 cm.
    acc_smooth: int = 4
    # Live (`solve --method isam2 --live`, pose_fit.LivePoseFit; live_fit false: step 1 alone
    # there): with each hop, live_iterations of Gauss-Newton (pose_fit.fit_blocks) on from the
    # hop before, and the body shape fitted to the first live_shape_s of a person's frames (their
    # frames before it held for it: live_hold_start), then held.
    live_fit: bool = True
    live_iterations: int = 1
    live_shape_s: float = 2.0
    # The live fit as a fixed lag (pose_fit.LivePoseFit): with each hop, a person's frames not
    # yet out and the live_refit_frames before them are fitted together, with the accelerations'
    # term and the torso, the corrections free every live_knot_every frames (linear between), and
    # the frames with live_lag_frames after them go out (16: the term's windows, +- acc_lag +
    # acc_smooth - 1 frames, closed on both sides; 0.27 s more latency at 60 Hz). 0: each hop
    # fitted alone, without the torso and the term (the live fit before its fixed lag). docs/live.md
    # has the measurements.
    live_lag_frames: int = 16
    live_refit_frames: int = 45
    live_knot_every: int = 7
    # A person's frames before their shape (the first live_shape_s) held until its fit and fitted
    # with it, their latency that much longer, once (false: out unfitted at the lag). Session 40,
    # the live column of the validation clips (looked at once for it): pairs mean 12.70 -> 11.43
    # cm (all six better), four people 9.83 -> 9.10; the development network's unseen clips 13.80
    # -> 11.68 (gipdb), 22.09 -> 19.64 (realistic); procedural development seeds 6.46 -> 6.57 and
    # 12.99 -> 13.13 (docs/live.md)
    live_hold_start: bool = True
    # The live fit's offsets' sigmas as a fraction of the network's: chosen before its fixed lag
    # (fitted_offset_sigma's measurements before the torso), and not again since (on a draft of the
    # lag, the development network's unseen clips: 0.35 / 0.5 / 0.8 gave 15.25 / 15.36 / 15.39 cm)
    live_offset_sigma: float = 0.8
    # Which IMUs' accelerations place the root's inertial motion (the graph's second differences,
    # `imu_sigma`), with the fitted sensor offsets (`sensor_offsets` "fitted"): "pelvis" (its IMU
    # alone, as before), "torso" (pelvis and head) or "all" (gipgraph/inertial.py,
    # `body_inertial_trans`). The batch only; the live tracker keeps the pelvis's. "all" against
    # "pelvis" (2026-12-25, docs/realistic_noise.md, its last section): development seeds
    # 30001-30024 gipdb 6.81 -> 6.55, realistic 10.60 -> 10.16 ("torso" 6.65, 10.31); the
    # validation clips' pairs 9.86 -> 9.48, four people 7.21 -> 7.08.
    inertial_sensors: str = "all"
    # m, the sigma of that mean's second differences between keyframes ("torso", "all"; the
    # pelvis's alone keeps the graph's imu_sigma, 8 mm): six IMUs' heading and acceleration errors
    # average out, so it is held tighter. Against 0.008 (2026-12-25, docs/realistic_noise.md, its
    # last section): development seeds 30001-30024 gipdb 6.55 -> 6.21, realistic 10.16 -> 9.55
    # (0.006: 6.37, 9.86; on 30001-30012, 5.90 / 9.47 at 0.004, 0.003 gave 5.85 / 9.39 and 0.002
    # 5.92 / 9.56, with one scene losing 2.3 and 4.8 cm); the validation clips' pairs 9.48 ->
    # 8.26, four people 7.08 -> 6.39.
    inertial_sigma: float = 0.004

    def __post_init__(self) -> None:
        if self.inertial_sensors not in INERTIAL_SENSORS:
            raise ValueError(f"inertial_sensors must be one of {', '.join(INERTIAL_SENSORS)}")
        if self.inertial_sigma <= 0:
            raise ValueError("inertial_sigma must be > 0 (m)")
        if self.live_iterations < 1 or self.live_shape_s <= 0:
            raise ValueError("live_iterations must be >= 1 and live_shape_s > 0")
        if self.live_lag_frames < 0 or self.live_refit_frames < 0 or self.live_knot_every < 1:
            raise ValueError("live_lag_frames and live_refit_frames must be >= 0, live_knot_every >= 1")
        if self.acc_sigma_m < 0 or self.acc_lag < 1 or self.acc_smooth < 1:
            raise ValueError("acc_sigma_m must be >= 0, acc_lag and acc_smooth >= 1")
        if min(self.mount_sigma_deg, self.shift_fit_sigma_m, self.torso_sigma_deg, self.torso_gate_deg) < 0:
            raise ValueError("mount_sigma_deg, shift_fit_sigma_m, torso_sigma_deg and torso_gate_deg must be >= 0")
        if min(self.range_sigma, self.huber_k, self.angle_sigma_deg, self.hinge_sigma_deg, self.shape_sigma,
               self.smooth_sigma_deg, self.fitted_offset_sigma, self.live_offset_sigma) <= 0:
            raise ValueError("range_sigma, huber_k, angle_sigma_deg, hinge_sigma_deg, shape_sigma, "
                             "smooth_sigma_deg, fitted_offset_sigma and live_offset_sigma must be > 0")
        if self.iterations < 1 or self.lbfgs_history < 1:
            raise ValueError("iterations and lbfgs_history must be >= 1")
        if self.sensor_offsets not in ("fitted", "network"):
            raise ValueError("sensor_offsets must be 'fitted' or 'network'")


@dataclass(frozen=True)
class ClockConfig:
    """Each person's IMU clock against the UWB clock, estimated from their same-person ranges
    before the priors are made (gipgraph/clocks.py); the solver's `[clock]` table."""

    estimate: bool = True
    # Each person's frame stamps with their jitter taken out first (clocks.regular_stamps: a
    # line per run of frames between gaps, where the stamps keep close to one): the pelvis IMU's
    # root motion integrates every step. Development scenes (2 people x 20 s, realistic, whose
    # stamps jitter by 2 ms; seeds 30001-30008, `scripts/noise_presets.py --set
    # clock.regular_stamps=false` against the default), rel_rmse cm off / on: oracle 6.71 / 4.93
    # (7 of 8 better; 4.92 with the jitter not simulated at all), network 13.20 / 13.23; gipdb
    # (steady stamps) unchanged.
    regular_stamps: bool = True
    # rounds of estimate and re-made priors: a network fed misaligned ranges leans toward their
    # timing, so its first lag falls short (development scenes, 2 x 12 s, seeds 30001-30006:
    # 58 ms found of 71, 50 of 56)
    passes: int = 3
    # s: the network's pose averaged over this long (the joints that carry no IMU) before it
    # predicts the same-person distances that the lags are tried on, so that their fast motion
    # is the IMUs' alone (pose_fit.imu_bone_sensors); 0: the pose as it is. A network fed the
    # ranges with the IMUs leans the joints it guesses toward the ranges' timing, and the lag
    # found then falls short. The oracle prior's pose reads no ranges and is taken as it is
    # (averaged, its clocks' rel_rmse on development seeds 30001-30012, realistic: 4.64 -> 5.65).
    # Network prior, 2 x 20 s, realistic, development seeds: the lags' rms error 24.4 -> 8.5 ms
    # (30001-30006, per-component draws); graph rel_rmse 10.95 -> 10.60 cm over 30001-30024
    # (docs/realistic_noise.md, its last section), exact clocks' ceiling reached on 30001-30012.
    pose_smooth_s: float = 1.0
    max_offset_s: float = 0.3  # the lags searched: +- this
    coarse_step_s: float = 0.01
    fine_step_s: float = 0.001
    # one lag per window of this many seconds; three clear windows or more fit a line (offset and
    # drift), fewer one offset; 0: one window for the whole session
    window_s: float = 30.0
    min_rows: int = 200  # a window with fewer same-person rows is skipped
    # a lag counts only where it lowers the residual cost at lag 0 by this fraction, and is
    # applied only where it reaches min_offset_s somewhere in the session. Development scenes
    # (2 x 12 s, seeds 30001-30006, the network's first round): synchronised clocks gain at most
    # 0.15 % (lags within 3.4 ms); offsets of 7-84 ms gain 0.03-25 %, 1 % typically
    min_gain: float = 0.003
    min_offset_s: float = 0.004

    def __post_init__(self) -> None:
        if not 0 < self.fine_step_s <= self.coarse_step_s <= self.max_offset_s:
            raise ValueError("clock needs 0 < fine_step_s <= coarse_step_s <= max_offset_s")
        if self.passes < 1 or self.pose_smooth_s < 0:
            raise ValueError("clock.passes must be >= 1 and clock.pose_smooth_s >= 0")
        if self.window_s < 0 or self.min_rows < 1 or not 0 <= self.min_gain < 1 or self.min_offset_s < 0:
            raise ValueError("clock needs window_s >= 0, min_rows >= 1, min_gain in [0, 1), min_offset_s >= 0")


@dataclass(frozen=True)
class RangeBiasConfig:
    """Each radio's range bias, estimated from the batch solution's residuals and taken off its
    ranges before the next solve (graph/range_bias.py has the estimate); the solver's
    `[range_bias]` table. The online tracker takes its warm-up solve's estimate off every later row."""

    # m, the prior std of one radio's bias (0: not estimated): the P330 manual's +-2-3 cm of a
    # DW1000 radio's range after calibration, per range, is about 1.8 cm a radio. On by default
    # because no real radio is free of it; set 0 where the ranges are known to carry none (a
    # simulation): there it costs a little (graph/range_bias.py has the measurements).
    sigma_m: float = 0.018
    # estimate and re-solve this many times (development scenes, as in range_bias.py: realistic
    # -0.96 / -1.16 cm at 3 / 6 rounds, gipdb +0.18 / +0.24)
    rounds: int = 3
    # m, the reweighting's Geman-McClure scale (0.08: realistic -0.96, gipdb +0.23 cm)
    scale_m: float = 0.04

    def __post_init__(self) -> None:
        if self.sigma_m < 0 or self.rounds < 0 or self.scale_m <= 0:
            raise ValueError("range_bias needs sigma_m >= 0, rounds >= 0 and scale_m > 0")


@dataclass(frozen=True)
class SolverConfig:
    """Every setting of the graph and the online tracker (the keys of a solver TOML, each
    commented where it is declared). Build one with `load_solver_config(path, overrides)` or
    `dataclasses.replace` of another; values are validated on construction."""

    keyframe_hz: float = 5.0
    range_reduce: str = "median"  # "median": one factor per pair and keyframe (its range_quantile); "none": every row
    # Quantile of the ranges of one pair and keyframe. NLOS paths only ever lengthen a range, so a
    # quantile below the median cancels part of that bias: on gipdb sessions 0.35 cut rel_rmse from
    # 6.2 to 4.5 cm, and cost 0.3 cm (3.05 -> 3.39) where no range was NLOS.
    range_quantile: float = 0.35
    within_ranges: bool = True
    # A between-person sensor pair is used at every between_stride-th keyframe (phases staggered,
    # rows moved to the pair's nearest active keyframe, none dropped); 0 = auto: ceil((P - 1) / 2)
    # for P people, so each person keeps 36-54 between-person factors per keyframe and the range
    # factor count grows linearly in people instead of quadratically. Measured (study people,
    # 3 seeds): auto took 4 people x 30 s from 1.89 to 1.29 s and 6 people from 4.41 to 2.76 s, but
    # mean rel_rmse rose 5.71 -> 6.20 and 4.71 -> 5.38 cm; the default keeps every pair. The
    # online tracker honours it too (a pair's rows wait for its keyframe): 8 people x 30 s (seed
    # 30021, oracle) update p95 31.5 -> 27.9 ms at auto, rel_rmse 4.44 -> 6.66 cm (iSAM2's own
    # update is ~22 ms of a keyframe's ~35 there, whatever the factors).
    between_stride: int = 1
    same: RangeNoiseConfig = field(default_factory=lambda: RangeNoiseConfig(0.05, "huber", HUBER_K))
    between: RangeNoiseConfig = field(default_factory=lambda: RangeNoiseConfig(0.12, "geman_mcclure", 1.0))
    anchor: RangeNoiseConfig = field(default_factory=lambda: RangeNoiseConfig(0.12, "cauchy", 1.0))
    accel_sigma: float = 0.05  # m, second difference of roots between keyframes, from the prior's trans
    # m, the same second difference from the IMUs' accelerations (gipgraph/inertial.py: the
    # pelvis's, or with fitted offsets the mean of those `pose.inertial_sensors` names) where the
    # prior carries it; 0: always the prior's
    imu_sigma: float = 0.008
    contact_sigma: float = 0.03  # m per keyframe step of a foot in contact
    # Each root's height above one shared floor, from its prior's pose (factors/floor.py), Huber
    # beyond 1.345 sigma; 0 switches the floor off. An inertial prior's vertical drift is what
    # horizontal ranges see worst. Chosen on development seeds only (procedural 30001-30010,
    # network prior: rel_rmse 9.54 / 8.25 / 8.02 cm at 0.05 / 0.1 / 0.2; pairs of real training
    # clips, seeds 30001-30003: 16.6 / 16.5 / 16.4 cm).
    floor_sigma: float = 0.1
    # displacement-prior sigma grows by this fraction of the distance at least; a prior may
    # state more (PersonPrior.drift_fraction: the network's is net.infer.NETWORK_DRIFT_FRACTION)
    drift_fraction: float = 0.02
    # s, the time constant of a velocity-bias state per person and keyframe: the part of the
    # prior's persistent velocity error (PersonPrior.vel_bias_sigma, m/s) beyond vel_bias_white
    # (in quadrature) as a first-order Gauss-Markov process v[k] = exp(-dt / tau) v[k-1] + noise
    # that each displacement prior carries (r[k] - r[k-1] - dt v[k-1] = the prior's step), in
    # place of stating it in every step as if its errors were independent; vel_bias_white m/s of
    # it stays in the steps. A person whose prior never states more than that (the oracle, and
    # the network on motion it knows) gets no state. 0: no state for anybody. Off by default:
    # at 1 s the development network's unseen clips went 10.92 -> 10.59 cm, the validation
    # clips' pairs 9.86 -> 9.86 (docs/real_motion.md, "A velocity-bias state in the graph").
    vel_bias_tau_s: float = 0.0
    vel_bias_white: float = 0.1
    # A step longer than gap_s in a person's IMU stream is a gap (a sensor dropped out, an app
    # restarted): no prior, contact or IMU factor across it, only a zero displacement at
    # gap_speed m/s per keyframe step and a smooth second difference, so the ranges place the
    # person alone. 4 people x 30 s, person 3's IMU and ranges cut for 10-20 s (development
    # seeds 30001, 30002; `simulate --fault dark:p3:10:20`): oracle prior, the
    # others' rel_rmse 10.74 / 5.48 cm before, 3.85 / 4.44 with it (5.50 / 3.71 with nobody dark),
    # the dark person's 31.4 / 34.1 -> 3.95 / 4.22; network prior 8.30 / 8.14 (7.48 / 8.27 full).
    gap_s: float = 0.25
    gap_speed: float = 2.0
    # m, the least offset-prior sigma of a keyframe inside such a gap: the nearest frame's pose is
    # all there is, and a person turns and bends in a second (a body's reach about its root)
    gap_offset_sigma: float = 0.3
    # m, the sigma of a zero second difference of the roots across a gap (1 m/s of velocity change
    # per 5 Hz keyframe step). Where the person's radios range on through the gap (a dead pelvis),
    # a tighter one dragged the path before the gap toward the one in it: development seeds
    # 30001-30004, p1's pelvis dead for 10-20 s of 30, network prior, rel_rmse 6.94 / 6.12 / 6.07
    # cm at 0.05 / 0.2 / 0.5 (`python scripts/dead_sensor.py 30001 30002 30003 30004 --sensors
    # pelvis --set gap_accel_sigma=...`); a dark person (no ranges either: scripts/dark_person.py
    # 30001-30004) gives the same figures, to the printed digit, at all three.
    gap_accel_sigma: float = 0.2
    # A sensor whose IMU repeats its last reading to the bit, with zero free acceleration, while
    # its radio is silent, for dead_s or longer, is dead there (gipgraph/dead_sensors.py: a dead
    # pelvis makes its person dark to the priors, a dead wrist or knee is held on the pelvis
    # sensor); 0: never looked for. Live (`--live`), found frame by frame once dead for dead_s.
    dead_s: float = 0.5
    convex_start: bool = True  # solve with Huber between-person ranges first, then the robust kernel
    # The Huber start uses every convex_thin-th between-person factor (staggered over pairs and
    # keyframes): it only has to pull the estimate into the robust kernel's basin, and the robust
    # solve then uses them all. 3 cut the optimiser's time ~20 % at equal rel_rmse (4x30 s 5.72 ->
    # 5.71, 2x30 s 3.88 -> 3.82, 2x120 s 7.43 -> 7.44 cm, oracle prior).
    convex_thin: int = 3
    convex_tol: float = 1e-2  # relative error tolerance of that first solve: it only has to reach the robust basin
    max_iterations: int = 30
    # The batch LM: "schur" eliminates each keyframe's sensor points in numpy and solves the roots
    # banded on gtsam's linearisation of the rest (graph/schur.py: the same cost, damping and
    # optimum, the ranges and offset priors never built as gtsam factors); "gtsam" runs gtsam's
    # LM on the whole graph of range factors.
    # 4 people x 30 s (`gipgraph bench`, oracle): see docs/measured.md's timing tables.
    optimiser: str = "schur"
    online_kernel: str = "huber"  # online: the between-person kernel of GroupTracker / --method isam2
    warmup_s: float = 5.0  # online (GroupTracker, --method isam2): seconds buffered before the first solve
    # online: the warm-up's solve is kept only where it leaves at most this share of the
    # between-person ranges beyond their kernel's threshold; otherwise the tracker buffers on and
    # solves again half a warm-up later, until warmup_max_s (then it keeps what it finds). Five
    # seconds of poor priors can place a large group in a wrong basin that the ranges then take
    # 20 s to leave: 8 people x 30 s under realistic noise, live (development seeds 30001-30008,
    # docs/live.md "Sparse same-person ranges"), the warm-ups left 16.5-18.8 % beyond, but one
    # 44.1 % (metres off for 20 s, rel_rmse 568 cm; the same scene from a 7.5 s warm-up: 18.8 %,
    # 18.01 cm); 2 and 4 people: 7.7-11.8 % under gipdb, 11.6-29.0 % under realistic. A retry
    # costs only a later first answer. 0: every warm-up kept.
    warmup_outlier_share: float = 0.35
    warmup_max_s: float = 15.0
    # online: iSAM2 relinearises a variable whose update exceeds this (gtsam's default, 0.1), and
    # looks for such variables every relinearize_skip updates (default 10). 0.2 is a trade for
    # large groups live: 8 people x 30 s, the tracker about a third faster (`gipgraph bench --live
    # --set ...`: 1.72 / 1.87 -> 1.96 / 2.28x real time) and rel_rmse +0.9 %; 2 people under
    # realistic noise +1.1-1.4 % (docs/live.md, session 41)
    isam2_relinearize_threshold: float = 0.1
    isam2_relinearize_skip: int = 10
    # online: a person whose newest frame is this many seconds behind the newest of anybody's is
    # dark (no IMU frames: a sensor or an app dropped out): keyframes go on without them (their
    # steps blind, as across a gap) instead of waiting until they are back. 0: always wait.
    online_dark_s: float = 1.0
    # online: a person back from a gap is placed again from their ranges: keyframes wait this
    # many seconds of the person's return for the ranges, then an offset search (as at the start)
    # puts the person where those ranges say, where that explains them better than the tracker's
    # own guess (the position before the gap plus the prior's motion). 0: no search.
    online_replace_s: float = 1.0
    # online: ranges that come late (over their own radio link, behind the IMU frames) are waited
    # for: a keyframe is built once a range row stamped after its window has come, or once the
    # frames are this many seconds past the window (a UWB outage holds the tracker back no more).
    # Ranges delivered 0.25 / 0.5 / 1 s after the frames, 2 people x 20 s, network prior, isam2
    # (development seeds 30001-30006, scripts/range_latency.py): without the wait online rel_rmse
    # 14.66 / 30.68 / 98.61 cm against 7.99 on time, smoothed 8.63 / 24.29 / 83.20 against 5.09
    # (their rows were taken by later keyframes); with the wait the smoothed figure is 5.09 at
    # every lag. Live, LivePriors waits for each person's same-person ranges the same way. 0: no wait.
    online_range_wait_s: float = 1.0
    # online: keyframes older than this many seconds leave the graph (gtsam's
    # IncrementalFixedLagSmoother marginalises them, half a lag at a time), keeping their last
    # estimate and covariance as data, so an update costs the same at any session length; 0 keeps
    # every keyframe in iSAM2. 4 people x 60 s (seed 40001, oracle prior): rel_rmse 6.96 / 5.20 /
    # 5.16 / 5.16 cm at 5 / 10 / 20 / 30 s and 5.17 with every keyframe; per-update p95 7.1 ms at
    # 10 s (every keyframe: 14.5), the same 7.7 ms at 300 s (every keyframe: 23.3).
    online_lag_s: float = 10.0
    relative_error_tol: float = 1e-3  # LM stops when the cost falls by less than this fraction
    offsets: OffsetSearchConfig = field(default_factory=OffsetSearchConfig)
    prior_check: PriorCheckConfig = field(default_factory=PriorCheckConfig)
    range_bias: RangeBiasConfig = field(default_factory=RangeBiasConfig)
    pose: PoseFitConfig = field(default_factory=PoseFitConfig)
    clock: ClockConfig = field(default_factory=ClockConfig)

    def __post_init__(self) -> None:
        if self.keyframe_hz <= 0:
            raise ValueError("keyframe_hz must be > 0")
        if self.isam2_relinearize_threshold <= 0 or self.isam2_relinearize_skip < 1:
            raise ValueError("isam2_relinearize_threshold must be > 0 and isam2_relinearize_skip >= 1")
        if self.online_dark_s < 0 or self.online_replace_s < 0 or self.online_range_wait_s < 0:
            raise ValueError("online_dark_s, online_replace_s and online_range_wait_s must be >= 0")
        if not 0 <= self.warmup_outlier_share <= 1 or self.warmup_max_s < self.warmup_s:
            raise ValueError("warmup_outlier_share must be in [0, 1] and warmup_max_s at least warmup_s")
        if self.online_lag_s < 0 or 0 < self.online_lag_s < self.warmup_s:
            raise ValueError("online_lag_s must be 0 (every keyframe stays in the graph) or at least warmup_s")
        if min(self.gap_s, self.gap_speed, self.gap_offset_sigma, self.gap_accel_sigma) <= 0:
            raise ValueError("gap_s, gap_speed, gap_offset_sigma and gap_accel_sigma must be > 0")
        if self.dead_s < 0:
            raise ValueError("dead_s must be >= 0 (0: dead sensors are not looked for)")
        if self.vel_bias_tau_s < 0 or self.vel_bias_white < 0:
            raise ValueError("vel_bias_tau_s (0: no velocity-bias state) and vel_bias_white must be >= 0")
        if self.imu_sigma < 0:
            raise ValueError("imu_sigma must be >= 0 (0: the prior's second differences only)")
        if self.floor_sigma < 0:
            raise ValueError("floor_sigma must be >= 0 (0: no floor)")
        if not 0.0 <= self.range_quantile <= 1.0:
            raise ValueError("range_quantile must be in [0, 1]")
        if self.convex_thin < 1:
            raise ValueError("convex_thin must be >= 1")
        if self.relative_error_tol <= 0 or self.convex_tol <= 0:
            raise ValueError("relative_error_tol and convex_tol must be > 0")
        if self.online_kernel not in KERNELS:
            raise ValueError(f"online_kernel {self.online_kernel!r} not one of {', '.join(KERNELS)}")
        if self.between_stride < 0:
            raise ValueError("between_stride must be >= 0 (0: auto)")
        if self.optimiser not in ("schur", "gtsam"):
            raise ValueError("optimiser must be 'schur' or 'gtsam'")
        if self.range_reduce not in ("median", "none"):
            raise ValueError("range_reduce must be 'median' or 'none'")


def between_stride(cfg: SolverConfig, people: int) -> int:
    """The between-person pair stride for `people` people (resolving 0 = auto)."""
    return cfg.between_stride or max(1, -(-(people - 1) // 2))


def load_solver_config(path: str | Path | None = None, overrides=()) -> SolverConfig:
    """SolverConfig's defaults, with the keys the solver TOML at `path` sets (None: none) and the
    `--set key=value` overrides."""
    return load_toml(SolverConfig, path, overrides)
