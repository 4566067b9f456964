"""`gipgraph view`: a result in 3-D over time, as a rerun recording (.rrd) or a video (.mp4).

Both draw the same scene (viz/scene.py): every person's skeleton (or, with `mesh`, the body
model's mesh: the stand-in's unless GIPGRAPH_SMPL names a real SMPL file), the six sensors, the
truth's skeleton in grey where a session is given, the 2-sigma ellipsoid of each root's marginal
covariance, and the between-person UWB links of each frame coloured by their residual against
the solved sensors (green 0 to red at 3 sigma and beyond: the ranges the robust kernel set aside).
The recording needs the optional `rerun-sdk` (`pip install 'gipgraph[view]'`, which `make demo`
installs); the video needs only matplotlib and an ffmpeg (the `imageio-ffmpeg` wheel's, or one on
PATH). Both are written beside their target and renamed into place.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from gipgraph.constants import SENSOR_NAMES, SMPL_PARENTS
from gipgraph.io.atomic import atomic_path
from gipgraph.viz.scene import OUTLIER_SIGMAS, SceneFrames

BONES = [(j, p) for j, p in enumerate(SMPL_PARENTS) if p >= 0]
TRUTH_RGB = (150, 150, 150)


class ViewerMissing(RuntimeError):
    """What `view` was asked for cannot be written here: an optional dependency is missing, or
    no output was named."""


def _person_rgb(k: int) -> tuple[int, int, int]:
    import matplotlib

    r, g, b, _ = matplotlib.colormaps["tab10"](k % 10)
    return int(255 * r), int(255 * g), int(255 * b)


def _residual_rgb(residual: np.ndarray) -> np.ndarray:
    """(K,) residuals in sigmas -> (K, 3) uint8, green through yellow to red at OUTLIER_SIGMAS."""
    import matplotlib

    rgba = matplotlib.colormaps["RdYlGn_r"](np.clip(residual / OUTLIER_SIGMAS, 0.0, 1.0))
    return (255 * rgba[:, :3]).astype(np.uint8)


def _ellipsoid(cov: np.ndarray, n_sigma: float = 2.0) -> tuple[np.ndarray, np.ndarray]:
    """Half sizes (3,) and rotation quaternion (x, y, z, w) of a covariance's n-sigma ellipsoid."""
    from scipy.spatial.transform import Rotation

    vals, vecs = np.linalg.eigh(cov)
    if np.linalg.det(vecs) < 0:
        vecs[:, 0] = -vecs[:, 0]
    return n_sigma * np.sqrt(np.maximum(vals, 0.0)), Rotation.from_matrix(vecs).as_quat()


def _bone_strips(joints: np.ndarray) -> np.ndarray:
    """(24, 3) joints -> (23, 2, 3) segments, one per bone."""
    return np.stack([joints[[c, p]] for c, p in BONES])


def record_rrd(frames: SceneFrames, path: str | Path, meshes: list[np.ndarray] | None = None, faces=None) -> Path:
    """Write the scene to a rerun recording at `path`. meshes: per person (F, V, 3) vertices."""
    try:
        import rerun as rr
    except ImportError:
        raise ViewerMissing("gipgraph view -o FILE.rrd needs rerun-sdk: pip install 'gipgraph[view]' "
                            "(or write a video: --video FILE.mp4)") from None
    path = Path(path)
    with atomic_path(path) as tmp:
        rec = rr.RecordingStream("gipgraph", recording_id=path.stem)
        rec.save(tmp)
        rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        rec.log("world/floor", rr.Boxes3D(centers=[_floor_centre(frames)], half_sizes=[_floor_half(frames)],
                                          colors=[(200, 200, 200)]), static=True)
        for f, t in enumerate(frames.t):
            rec.set_time("time", duration=float(t))
            for k, pid in enumerate(frames.ids):
                rgb = _person_rgb(k)
                rec.log(f"world/{pid}/skeleton", rr.LineStrips3D(_bone_strips(frames.joints[k, f]), colors=rgb, radii=0.012))
                rec.log(f"world/{pid}/sensors", rr.Points3D(frames.sensors[k, f], colors=rgb, radii=0.03,
                                                            labels=list(SENSOR_NAMES)))
                if meshes is not None:
                    rec.log(f"world/{pid}/body", rr.Mesh3D(vertex_positions=meshes[k][f], triangle_indices=faces,
                                                           albedo_factor=(*rgb, 160)))
                if frames.truth_joints is not None:
                    rec.log(f"world/{pid}/truth", rr.LineStrips3D(_bone_strips(frames.truth_joints[k, f]),
                                                                  colors=TRUTH_RGB, radii=0.006))
                if frames.cov is not None:
                    half, quat = _ellipsoid(frames.cov[k, f])
                    rec.log(f"world/{pid}/root_2sigma", rr.Ellipsoids3D(centers=[frames.joints[k, f, 0]],
                                                                        half_sizes=[half], quaternions=[quat], colors=rgb))
            if frames.links is not None:
                now = frames.link_frame == f
                segments = np.stack([frames.links.a[now], frames.links.b[now]], axis=1)
                rec.log("world/uwb", rr.LineStrips3D(segments, colors=_residual_rgb(frames.links.residual[now]),
                                                     radii=0.004))
        rec.flush()
        rec.disconnect()
    return path


def _extent(frames: SceneFrames) -> tuple[np.ndarray, np.ndarray]:
    pts = frames.joints.reshape(-1, 3)
    if frames.truth_joints is not None:
        pts = np.concatenate([pts, frames.truth_joints.reshape(-1, 3)])
    return pts.min(axis=0), pts.max(axis=0)


def _floor_centre(frames: SceneFrames) -> np.ndarray:
    lo, hi = _extent(frames)
    return np.array([(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, lo[2] - 0.005])


def _floor_half(frames: SceneFrames) -> np.ndarray:
    lo, hi = _extent(frames)
    return np.array([(hi[0] - lo[0]) / 2 + 0.5, (hi[1] - lo[1]) / 2 + 0.5, 0.005])


def draw_frame(ax, frames: SceneFrames, f: int) -> None:
    """One frame of the scene on a matplotlib 3-D axis (cleared first): one line collection per
    skeleton and one for the links, so a frame costs a few artists, not one per segment."""
    from mpl_toolkits.mplot3d.art3d import Line3DCollection

    now = frames.joints[:, f].reshape(-1, 3)  # the camera follows the people
    if frames.truth_joints is not None:
        now = np.concatenate([now, frames.truth_joints[:, f].reshape(-1, 3)])
    lo, hi = now.min(axis=0), now.max(axis=0)
    centre, half = (lo + hi) / 2, max(float(np.max(hi[:2] - lo[:2])) / 2 + 0.5, 1.25)
    floor, top = _extent(frames)[0][2], max(float(hi[2]) + 0.3, _extent(frames)[0][2] + 2.0)
    ax.cla()
    for k, pid in enumerate(frames.ids):
        c = np.array(_person_rgb(k)) / 255
        if frames.truth_joints is not None:
            ax.add_collection3d(Line3DCollection(_bone_strips(frames.truth_joints[k, f]), colors="0.6", linewidths=1))
        ax.add_collection3d(Line3DCollection(_bone_strips(frames.joints[k, f]), colors=[c], linewidths=2))
        ax.scatter(*frames.sensors[k, f].T, color=c, s=12, depthshade=False)
        ax.text(*frames.joints[k, f, 15] + [0, 0, 0.25], pid, color=c, fontsize=8)
    if frames.links is not None:
        now = frames.link_frame == f
        if now.any():
            segments = np.stack([frames.links.a[now], frames.links.b[now]], axis=1)
            ax.add_collection3d(Line3DCollection(segments, colors=_residual_rgb(frames.links.residual[now]) / 255,
                                                 linewidths=0.6, alpha=0.7))
    ax.set_xlim(centre[0] - half, centre[0] + half)
    ax.set_ylim(centre[1] - half, centre[1] + half)
    ax.set_zlim(floor, top)
    ax.set_box_aspect((2 * half, 2 * half, top - floor))  # metres alike on every axis
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(f"t = {frames.t[f]:.2f} s   (grey: truth; links: UWB, green = fits, red = >= 3 sigma off)",
                 fontsize=8)


def _ffmpeg() -> str:
    try:
        import imageio_ffmpeg

        return imageio_ffmpeg.get_ffmpeg_exe()
    except (ImportError, RuntimeError):
        import shutil

        exe = shutil.which("ffmpeg")
        if exe is None:
            raise ViewerMissing("gipgraph view --video needs ffmpeg: pip install 'gipgraph[view]' "
                                "(imageio-ffmpeg ships one) or put ffmpeg on PATH") from None
        return exe


def write_video(frames: SceneFrames, path: str | Path, fps: float) -> Path:
    """The scene as an H.264 video at `path`, one picture per frame of `frames` played at fps."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.animation import FFMpegWriter

    matplotlib.rcParams["animation.ffmpeg_path"] = _ffmpeg()
    path = Path(path)
    fig = plt.figure(figsize=(6.4, 4.8), dpi=100)
    ax = fig.add_subplot(projection="3d")
    ax.view_init(elev=25, azim=-60)
    writer = FFMpegWriter(fps=fps, codec="libx264", extra_args=["-pix_fmt", "yuv420p", "-f", "mp4"])
    try:
        with atomic_path(path) as tmp, writer.saving(fig, str(tmp), dpi=100):
            for f in range(len(frames.t)):
                draw_frame(ax, frames, f)
                writer.grab_frame()
    finally:
        plt.close(fig)
    return path


def write_still(frames: SceneFrames, path: str | Path, at_s: float | None) -> Path:
    """The video's picture nearest `at_s` seconds (default: the middle) as a PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from gipgraph.geometry import nearest_index

    f = len(frames.t) // 2 if at_s is None else int(nearest_index(frames.t, np.array([at_s]))[0])
    fig = plt.figure(figsize=(6.4, 4.8), dpi=100)
    ax = fig.add_subplot(projection="3d")
    ax.view_init(elev=25, azim=-60)
    draw_frame(ax, frames, f)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png")
    plt.close(fig)
    return Path(path)


def view_result(result, session=None, rrd: str | Path | None = None, video: str | Path | None = None,
                fps: float = 30.0, video_fps: float = 15.0, mesh: bool = False, body=None,
                still: str | Path | None = None, at_s: float | None = None) -> list[Path]:
    """`gipgraph view`: the recording, the video and/or one still of a result; returns the paths written."""
    from gipgraph.body import load_body_model
    from gipgraph.geometry import nearest_index
    from gipgraph.viz.scene import scene_frames

    if rrd is None and video is None and still is None:
        raise ViewerMissing("view: nothing to write; give -o FILE.rrd, --video FILE.mp4 or --still FILE.png")
    body = body or load_body_model()
    written = []
    if rrd is not None:
        frames = scene_frames(result, session, fps, body)
        meshes = None
        if mesh:
            at = [nearest_index(p.t, frames.t) for p in result.people]
            meshes = [body.forward_np(p.pose[i], p.trans[i] + frames.shift).vertices for p, i in zip(result.people, at)]
        written.append(record_rrd(frames, rrd, meshes, body.faces))
    if video is not None or still is not None:
        pictures = scene_frames(result, session, video_fps, body)
        if video is not None:
            written.append(write_video(pictures, video, video_fps))
        if still is not None:
            written.append(write_still(pictures, still, at_s))
    return written

