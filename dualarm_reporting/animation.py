"""The animation of a run (``animation.gif``; ``animation.mp4`` too where ffmpeg exists). No rclpy.

One frame every :data:`FRAME_PERIOD_S` of sim time from the time series of a run (columns of
docs/architecture.md), played at :data:`FPS` frames per second (real time; the last frame is held
for :data:`HOLD_LAST_MS`). Left: the plane with both arms, the tips, the load (coloured by its
friction state), the contact-force arrows, the load reference and the path so far -- the markers
of ``dualarm_model.scene.SceneBuilder``, the same ones the plant publishes on
``visualization/markers``; right: the friction margin (with the held / at the limit / slipping
bands) and F1, F2 with a cursor at the frame's time. Matplotlib Agg with blitting (the static
parts are drawn once), one 128-colour palette for all frames (no dithering), written with pillow.
"""

from __future__ import annotations

import math
import shutil
import subprocess
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Mapping, Sequence

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402
from matplotlib.patches import FancyArrow, Patch, Rectangle  # noqa: E402

from dualarm_model import scene as sc  # noqa: E402
from dualarm_msgs_util.names import JOINT_NAMES  # noqa: E402

#: Sim time between two frames (s).
FRAME_PERIOD_S = 0.04
#: Playback rate (frames/s): with FRAME_PERIOD_S, real time.
FPS = 25
#: How long the last frame stays (ms) before the GIF loops.
HOLD_LAST_MS = 2000
#: Figure size (inches) and resolution (dots per inch): 800 x 400 pixels.
FIGSIZE_IN = (10.0, 5.0)
DPI = 80
PALETTE_COLORS = 128


@dataclass(frozen=True)
class Animation:
    """What :func:`write_animation` wrote: the GIF, the MP4 (None without ffmpeg), the number of
    frames, the GIF's size (bytes) and the wall time it took (s)."""

    gif: Path
    mp4: Path | None
    frames: int
    bytes: int
    seconds: float


def frame_rows(t: np.ndarray, period_s: float = FRAME_PERIOD_S) -> np.ndarray:
    """Row indices of the frames: the first row at or after t_0 + i period (i = 0, 1, ...), and
    the last row."""
    t = np.asarray(t, dtype=float)
    n = int(math.floor((t[-1] - t[0]) / period_s + 1e-9)) + 1
    rows = np.searchsorted(t, t[0] + period_s * np.arange(n) - 1e-9)
    rows = np.unique(np.clip(rows, 0, len(t) - 1))
    return rows if rows[-1] == len(t) - 1 else np.append(rows, len(t) - 1)


def release_time(events: Sequence[Mapping]) -> float:
    """Sim time of the first ``release`` (or, mujoco model, ``drop``) event (s), +inf without
    one: from then on the load is drawn as released."""
    ts = [float(e["t_s"]) for e in events if e.get("kind") in ("release", "drop")]
    return min(ts) if ts else math.inf


def render_frames(
    series: Mapping[str, np.ndarray],
    events: Sequence[Mapping],
    builder: sc.SceneBuilder,
    *,
    title: str,
    mg_over_2mu_N: float,
    period_s: float = FRAME_PERIOD_S,
    dpi: int = DPI,
) -> list[np.ndarray]:
    """The frames as (h, w, 3) uint8 RGB arrays: the still parts drawn once (the scene's view,
    the friction margin and the normal forces over the whole run), then per frame the moving
    parts blitted over them."""
    s = series
    t = np.asarray(s["t_s"], dtype=float)
    rows = frame_rows(t, period_s)
    q = np.column_stack([s[f"q_{j}"] for j in JOINT_NAMES])
    t_rel = release_time(events)
    slips = sorted(float(e["t_s"]) for e in events if e.get("kind") in ("slip", "release", "drop"))
    fig, ax, axm, axf = _layout(title, dpi)
    _draw_scene(ax, builder, *_view_limits(s, builder, q[rows], t <= t_rel))
    _draw_margin(axm, t, s["friction_margin_N"], builder, slips)
    _draw_forces(axf, t, s, mg_over_2mu_N)
    for a in (ax, axm, axf):
        a.grid(alpha=0.3)
        a.tick_params(labelsize=7)
    moving = _Moving(fig, ax, axm, axf, builder.load_width_m)
    fig.canvas.draw()
    background = fig.canvas.copy_from_bbox(fig.bbox)
    frames: list[np.ndarray] = []
    builder.reset()
    for k in rows:
        markers = builder.frame(
            t[k],
            q[k],
            (s["load_x_m"][k], s["load_y_m"][k]),
            bool(s["grasped"][k]),
            bool(t[k] >= t_rel),
            s["F1_N"][k],
            s["F2_N"][k],
            s["Fs1y_N"][k],
            s["Fs2y_N"][k],
            s["friction_margin_N"][k],
            float(s["load_z_m"][k]) if "load_z_m" in s else 0.0,
        )
        fig.canvas.restore_region(background)
        moving.draw(t[k], {(x.ns, x.id): x for x in markers})
        fig.canvas.blit(fig.bbox)
        frames.append(np.asarray(fig.canvas.buffer_rgba())[:, :, :3].copy())
    plt.close(fig)
    return frames


def _layout(title: str, dpi: int):
    """The figure: the scene on the left, the friction margin and the normal forces on the
    right (sharing the time axis)."""
    fig = plt.figure(figsize=FIGSIZE_IN, dpi=dpi)
    gs = fig.add_gridspec(
        2,
        2,
        width_ratios=[1.45, 1],
        left=0.06,
        right=0.985,
        top=0.9,
        bottom=0.09,
        wspace=0.2,
        hspace=0.32,
    )
    ax = fig.add_subplot(gs[:, 0])
    axm = fig.add_subplot(gs[0, 1])
    axf = fig.add_subplot(gs[1, 1], sharex=axm)
    fig.suptitle(title, fontsize=11)
    return fig, ax, axm, axf


def _view_limits(s: Mapping, builder: sc.SceneBuilder, q_frames: np.ndarray, held: np.ndarray):
    """Lower-left and upper-right corner of the scene's view: every frame's arms, the load
    while held (a load let go, or dropped and flung, leaves the view rather than zoom it) and
    the load reference, with 0.12 m around."""
    pts = np.concatenate(
        [sc.arm_points(builder.bases, builder.L, qk).reshape(-1, 2) for qk in q_frames]
    )
    load_xy = np.column_stack([s["load_x_m"], s["load_y_m"]])[held]
    allp = np.concatenate([pts, load_xy, builder.reference])
    return allp.min(axis=0) - 0.12, allp.max(axis=0) + 0.12


def _draw_scene(ax, builder: sc.SceneBuilder, lo: np.ndarray, hi: np.ndarray) -> None:
    """The still parts of the scene: view, load reference, arm bases, legend."""
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_aspect("equal", adjustable="box")
    ax.set_ylabel("y (m)", fontsize=8)
    ax.plot(builder.reference[:, 0], builder.reference[:, 1], ":", color="k", lw=1.5)
    for arm, mk in ((0, "s"), (1, "D")):
        ax.plot(*builder.bases[arm], mk, color="k", ms=7)
    handles = [
        Patch(
            fc=sc.STATE_COLOR[k][:3], alpha=sc.STATE_COLOR[k][3], ec="k", lw=0.5, label=f"load {k}"
        )
        for k in sc.FRICTION_STATES
    ]
    handles += [
        Line2D([], [], ls=":", color="k", label="load reference"),
        Line2D([], [], color=sc.PATH_COLOR[:3], label="load path"),
        Line2D(
            [],
            [],
            color=sc.FORCE_COLOR[:3],
            lw=2,
            label=f"tip force, {builder.force_scale_m_per_N * 1e3:g} mm/N",
        ),
    ]
    ax.legend(
        handles=handles,
        loc="upper center",
        bbox_to_anchor=(0.5, -0.06),
        fontsize=7,
        ncol=4,
        frameon=False,
    )


def _draw_margin(axm, t: np.ndarray, margin_N, builder: sc.SceneBuilder, slips) -> None:
    """The friction margin over the run on bands of the friction states, the slip events
    marked."""
    margin = np.where(np.isfinite(margin_N), margin_N, np.nan)
    band, tol = builder.band_N, builder.slip_tolerance_N
    fin = margin[np.isfinite(margin)]
    mlo, mhi = min(fin.min(initial=0.0), -band), max(fin.max(initial=0.0), 2.0 * band)
    pad = 0.08 * (mhi - mlo)
    mlo, mhi = mlo - pad, mhi + pad
    axm.axhspan(mlo, -tol, color=sc.STATE_COLOR[sc.SLIPPING][:3], alpha=0.15, lw=0)
    axm.axhspan(-tol, band, color=sc.STATE_COLOR[sc.LIMIT][:3], alpha=0.3, lw=0)
    axm.axhspan(band, mhi, color=sc.STATE_COLOR[sc.HELD][:3], alpha=0.15, lw=0)
    axm.plot(t, margin, color="0.25", lw=0.7)
    if slips:
        at = [margin[min(int(np.searchsorted(t, x - 1e-9)), len(t) - 1)] for x in slips]
        axm.plot(
            slips,
            [0.0 if not math.isfinite(m) else m for m in at],
            "v",
            color=sc.STATE_COLOR[sc.SLIPPING][:3],
            ms=5,
            label=f"slip events ({len(slips)})",
        )
        axm.legend(loc="upper right", fontsize=6.5)
    axm.set_ylim(mlo, mhi)
    axm.set_ylabel("friction margin (N)", fontsize=8)


def _draw_forces(axf, t: np.ndarray, s: Mapping, mg_over_2mu_N: float) -> None:
    """The normal forces over the run and Mg/2mu."""
    axf.plot(t, s["F1_N"], color="tab:blue", lw=0.8, label="F1 (arm 1)")
    axf.plot(t, s["F2_N"], color="tab:red", lw=0.8, label="F2 (arm 2)")
    axf.axhline(
        mg_over_2mu_N, color="k", lw=0.7, ls="-.", label=f"Mg/2$\\mu$ = {mg_over_2mu_N:.2f} N"
    )
    axf.set_ylabel("normal force (N)", fontsize=8)
    axf.set_xlabel("time t (s)", fontsize=8)
    axf.legend(loc="upper right", fontsize=6.5)


class _Moving:
    """The animated artists: arms, joints, tips, load, its path, the tip force arrows, the
    status text and the time cursors; :meth:`draw` sets them from one frame's markers."""

    def __init__(self, fig, ax, axm, axf, load_width_m: float):
        self.ax, self.axm, self.axf, self.d1 = ax, axm, axf, load_width_m
        self.arms = [
            ax.plot(
                [], [], "-", color=sc.ARM_COLOR[a][:3], lw=5, solid_capstyle="round", animated=True
            )[0]
            for a in (0, 1)
        ]
        self.joints = ax.plot([], [], "o", color=sc.JOINT_COLOR[:3], ms=6, animated=True)[0]
        self.tips = ax.plot([], [], "o", color=sc.TIP_COLOR[:3], ms=4, animated=True)[0]
        d1 = load_width_m
        self.box = ax.add_patch(Rectangle((0.0, 0.0), d1, d1, ec="k", lw=0.8, animated=True))
        self.path = ax.plot([], [], "-", color=sc.PATH_COLOR[:3], lw=1.5, animated=True)[0]
        self.text = ax.text(
            0.02,
            0.98,
            "",
            transform=ax.transAxes,
            va="top",
            fontsize=8.5,
            family="monospace",
            animated=True,
            bbox=dict(fc="white", ec="0.7", alpha=0.85),
        )
        self.cursors = [a.axvline(0.0, color="k", lw=0.8, animated=True) for a in (axm, axf)]
        self.arrows: list = []

    def draw(self, t: float, m: Mapping) -> None:
        """Set every moving artist from the markers ``m`` ({(ns, id): Marker}) of time ``t``
        and draw them."""
        for a in (0, 1):
            self.arms[a].set_data(*np.array(m["links", a].points)[:, :2].T)
        self.joints.set_data(*np.array(m["joints", 0].points)[:, :2].T)
        self.tips.set_data(*np.array(m["fingertips", 0].points)[:, :2].T)
        load, d1 = m["load", 0], self.d1
        self.box.set_xy((load.position[0] - d1 / 2.0, load.position[1] - d1 / 2.0))
        self.box.set_facecolor(load.color)
        self.path.set_data(*np.array(m["load_path", 0].points)[:, :2].T)
        for a in self.arrows:
            a.remove()
        self.arrows = [
            self.ax.add_patch(_arrow(m["contact_forces", i]))
            for i in (0, 1)
            if m["contact_forces", i].action == "add"
        ]
        self.text.set_text(m["status", 0].text.replace("; ", "\n"))
        for c in self.cursors:
            c.set_xdata([t, t])
        for art in (self.path, self.box, *self.arms, self.joints, self.tips, *self.arrows):
            self.ax.draw_artist(art)
        self.ax.draw_artist(self.text)
        self.axm.draw_artist(self.cursors[0])
        self.axf.draw_artist(self.cursors[1])


def _arrow(f) -> FancyArrow:
    """A tip force marker as an arrow."""
    (x0, y0, _), (x1, y1, _) = f.points
    return FancyArrow(
        x0,
        y0,
        x1 - x0,
        y1 - y0,
        width=0.01,
        head_width=0.03,
        head_length=0.025,
        length_includes_head=True,
        color=f.color[:3],
        animated=True,
    )


def write_gif(frames: Sequence[np.ndarray], path: Path, fps: int = FPS) -> Path:
    """An endless GIF of ``frames`` at ``fps`` (the last one held :data:`HOLD_LAST_MS`)."""
    from PIL import Image

    picks = np.linspace(0, len(frames) - 1, min(6, len(frames))).astype(int)
    palette = Image.fromarray(np.concatenate([frames[i] for i in picks], axis=0)).quantize(
        colors=PALETTE_COLORS, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE
    )
    images = [
        Image.fromarray(f).quantize(palette=palette, dither=Image.Dither.NONE) for f in frames
    ]
    durations = [round(1000 / fps)] * len(images)
    durations[-1] = HOLD_LAST_MS
    images[0].save(path, save_all=True, append_images=images[1:], duration=durations, loop=0)
    return path


def find_ffmpeg() -> str | None:
    """An ffmpeg executable: the one on PATH, else the binary of the ``imageio-ffmpeg`` package
    when it is installed; None without either."""
    exe = shutil.which("ffmpeg")
    if exe is not None:
        return exe
    try:
        import imageio_ffmpeg
    except ImportError:
        return None
    try:
        return imageio_ffmpeg.get_ffmpeg_exe()
    except RuntimeError:
        return None


def write_mp4(
    frames: Sequence[np.ndarray], path: Path, fps: int = FPS, ffmpeg: str | None = None
) -> Path | None:
    """H.264 MP4 of ``frames`` through ffmpeg (``ffmpeg`` or the one on PATH); None without one."""
    exe = ffmpeg or find_ffmpeg()
    if exe is None:
        return None
    h, w, _ = frames[0].shape
    cmd = [
        exe,
        "-y",
        "-loglevel",
        "error",
        "-f",
        "rawvideo",
        "-pix_fmt",
        "rgb24",
        "-s",
        f"{w}x{h}",
        "-r",
        str(fps),
        "-i",
        "-",
        "-vf",
        "pad=ceil(iw/2)*2:ceil(ih/2)*2",
        "-c:v",
        "libx264",
        "-pix_fmt",
        "yuv420p",
        str(path),
    ]
    subprocess.run(
        cmd,
        input=b"".join(np.ascontiguousarray(f).tobytes() for f in frames),
        check=True,
        capture_output=True,
        timeout=120,
    )
    return path


def write_animation(
    series: Mapping[str, np.ndarray],
    events: Sequence[Mapping],
    robot,
    task,
    gif: str | Path,
    *,
    title: str,
    slip_tolerance_N: float = 1e-6,
    period_s: float = FRAME_PERIOD_S,
    fps: int = FPS,
    mp4: bool = True,
) -> Animation:
    """Write ``gif`` (and, with ``mp4`` and ffmpeg on PATH, the same frames as ``.mp4`` beside
    it) for one run: ``series`` (time-series columns), its ``events``, ``robot``/``task``
    (``RobotParams``/``TaskParams``: geometry, load reference) and the plant's slip tolerance
    (N)."""
    t0 = time.perf_counter()
    gif = Path(gif)
    builder = sc.SceneBuilder.for_robot(robot, task, slip_tolerance_N=slip_tolerance_N)
    frames = render_frames(
        series,
        events,
        builder,
        title=title,
        mg_over_2mu_N=robot.min_grip_force_N,
        period_s=period_s,
    )
    write_gif(frames, gif, fps)
    video = write_mp4(frames, gif.with_suffix(".mp4"), fps) if mp4 else None
    return Animation(gif, video, len(frames), gif.stat().st_size, time.perf_counter() - t0)
