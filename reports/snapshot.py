"""Pictures of a run's scene (the paper's Fig. 1 for any frame): `granval snapshot RUN.h5 --frame K --out PNG`.

Two views of one frame, each to scale: the side view (x-y, looking along +z through the front glass) and the top
view (x-z, looking down -y). Particles are discs of their own radius coloured by speed, nearer ones drawn over
farther ones; fixed beads (rough walls) grey. The geometry comes from the scene stored in the run
(`granval.overrides.scene_of_run`): plane walls as lines, the hopper plates (segments) as outlines, the slit, the
drag zone of Eq. 18 and the [statistics] window as dashed boxes. `frame_strip` puts side views of several frames
next to each other to show the flow.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from granval.integrity import written_whole

# (title, horizontal axis, vertical axis, axis the view looks along, nearer = larger or smaller coordinate)
SIDE = ("side view (x-y)", 0, 1, 2, "smaller")   # the viewer stands in front of the z = 0 glass
TOP = ("top view (x-z)", 0, 2, 1, "larger")      # the viewer looks down from above
AXES = "xyz"
FIXED_GREY = "0.62"
COLOURS = dict(wall="0.15", plate="0.25", slit="tab:red", drag="tab:orange", window="tab:blue", box="0.55")


def snapshot(run: str | Path, out: str | Path, *, frame: int = -1, y_range=None, dpi: int = 150) -> Path:
    """Side and top view of one frame of `run` to the PNG `out`, with a speed colour bar."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from granval.overrides import scene_of_run
    from granval.trajectory import read_trajectory, trajectory_frames
    traj = read_trajectory(run, frames=[frame])
    scene = scene_of_run(traj.attrs)
    lo, hi = _limits(traj, y_range)
    speed = np.linalg.norm(traj.velocity[0], axis=1)
    norm = _speed_norm(speed[~traj.fixed])
    side_w, side_h = _panel_size(lo, hi, SIDE, height=9.0, width=3.6)
    top_w, top_h = _panel_size(lo, hi, TOP, height=3.0, width=3.6)
    margin, legend_h = 0.75, 2.0
    right_h = top_h + legend_h + 1.0
    width, height = side_w + top_w + 3.2 * margin, max(side_h, right_h) + 2.0 * margin
    fig = plt.figure(figsize=(width, height))
    side = fig.add_axes([margin / width, margin / height, side_w / width, side_h / height])
    x_right = (side_w + 2.2 * margin) / width
    top_y = height - margin - 0.3 - top_h
    top = fig.add_axes([x_right, top_y / height, top_w / width, top_h / height])
    for ax, view in ((side, SIDE), (top, TOP)):
        _draw(ax, view, traj, 0, speed, norm, scene, lo, hi)
    _legend(fig, scene, x_right, (top_y - 0.45) / height)
    bar = fig.add_axes([x_right, (top_y - 0.75 - legend_h) / height, top_w / width, 0.14 / height])
    _colour_bar(fig, bar, norm)
    total = trajectory_frames(run)
    fig.suptitle(f"{Path(run).name}: t = {traj.time[0]:.4g} s, frame {frame % total} of {total}",
                 x=0.02, ha="left", fontsize=10)
    return _save(fig, out, dpi)


def frame_strip(run: str | Path, out: str | Path, *, count: int = 6, y_range=None, dpi: int = 130) -> Path:
    """Side views of `count` frames spread evenly over the run, side by side at one scale and one speed scale."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from granval.overrides import scene_of_run
    from granval.trajectory import read_trajectory, trajectory_frames
    total = trajectory_frames(run)
    picks = sorted({int(round(k)) for k in np.linspace(0, total - 1, max(1, count))})
    traj = read_trajectory(run, frames=picks)
    scene = scene_of_run(traj.attrs)
    lo, hi = _limits(traj, y_range)
    speeds = np.linalg.norm(traj.velocity, axis=2)
    norm = _speed_norm(speeds[:, ~traj.fixed].ravel())
    panel_w, panel_h = _panel_size(lo, hi, SIDE, height=5.5, width=1.9)
    gap, margin, bottom = 0.15, 0.6, 1.25
    width = len(picks) * (panel_w + gap) + 2 * margin
    height = panel_h + bottom + 0.6
    fig = plt.figure(figsize=(width, height))
    for j, k in enumerate(picks):
        ax = fig.add_axes([(margin + j * (panel_w + gap)) / width, bottom / height, panel_w / width,
                           panel_h / height])
        _draw(ax, SIDE, traj, j, speeds[j], norm, scene, lo, hi, labels=j == 0)
        ax.set_title(f"t = {traj.time[j]:.3g} s", fontsize=8)
        if j:
            ax.tick_params(labelleft=False)
    bar = fig.add_axes([margin / width, 0.55 / height, min(3.0, width - 2 * margin) / width, 0.12 / height])
    _colour_bar(fig, bar, norm)
    fig.suptitle(f"{Path(run).name}: side views of {len(picks)} frames", x=0.02, ha="left", fontsize=9)
    return _save(fig, out, dpi)


def _limits(traj, y_range):
    """The region drawn: the box where it is finite, else the particles' extent padded by the largest radius."""
    pad = float(traj.radius.max())
    lo = np.where(traj.box_hi > traj.box_lo, traj.box_lo, traj.position[0].min(axis=0) - pad)
    hi = np.where(traj.box_hi > traj.box_lo, traj.box_hi, traj.position[0].max(axis=0) + pad)
    if y_range is not None:
        lo[1], hi[1] = y_range
    return lo - 1.5 * pad, hi + 1.5 * pad    # a margin: walls on the box faces stay visible


def _panel_size(lo, hi, view, *, height, width):
    """Inches of a panel at one scale for both of its axes, fitting inside width x height."""
    _, a, b, _, _ = view
    span_a, span_b = hi[a] - lo[a], hi[b] - lo[b]
    scale = min(width / span_a, height / span_b)
    return span_a * scale, span_b * scale


def _speed_norm(speed):
    from matplotlib.colors import Normalize
    top = float(np.percentile(speed, 99)) if len(speed) else 1.0
    return Normalize(0.0, top if top > 0 else 1.0)


def _draw(ax, view, traj, k, speed, norm, scene, lo, hi, labels=True):
    """One view of frame k: discs to scale (nearest on top), then the scene's geometry outlined."""
    from matplotlib.collections import EllipseCollection
    from matplotlib.colors import to_rgba
    from matplotlib import colormaps
    title, a, b, c, nearer = view
    x = traj.position[k]
    order = np.argsort(x[:, c] if nearer == "larger" else -x[:, c], kind="stable")   # far first, near last
    colours = colormaps["viridis"](norm(speed))
    colours[traj.fixed] = to_rgba(FIXED_GREY)
    d = 2.0 * traj.radius[order]
    ax.add_collection(EllipseCollection(d, d, np.zeros_like(d), units="xy", offsets=x[order][:, [a, b]],
                                        offset_transform=ax.transData, facecolors=colours[order],
                                        edgecolors="0.25", linewidths=0.15))
    ax.add_patch(_rectangle(lo, hi, a, b, COLOURS["box"], ":", 0.8))
    if scene is not None:
        _geometry(ax, scene, a, b, lo, hi)
    ax.set_xlim(lo[a], hi[a])
    ax.set_ylim(lo[b], hi[b])
    ax.set_aspect("equal")
    ax.tick_params(labelsize=7)
    if labels:
        ax.set_xlabel(f"{AXES[a]} (m)", fontsize=8)
        ax.set_ylabel(f"{AXES[b]} (m)", fontsize=8)
        ax.set_title(title, fontsize=9) if not ax.get_title() else None


def _geometry(ax, scene, a, b, lo, hi):
    from matplotlib.colors import to_rgba
    from matplotlib.patches import Polygon

    from granval.comparison.from_scene import walls_span
    span = float(np.max(hi - lo)) * 4.0
    for plane in scene.planes:
        n = plane.normal
        if abs(n[a]) < 1e-12 and abs(n[b]) < 1e-12:
            continue   # parallel to this view: seen face on, no line
        p = np.array([plane.point[a], plane.point[b]])
        direction = np.array([-n[b], n[a]]) / np.hypot(n[a], n[b])
        ends = np.array([p - span * direction, p + span * direction])
        ax.plot(ends[:, 0], ends[:, 1], color=COLOURS["wall"], lw=1.6, zorder=3)
    for seg in scene.segments:
        corners = np.array([seg.corner, seg.corner + seg.edge1, seg.corner + seg.edge1 + seg.edge2,
                            seg.corner + seg.edge2])
        ax.add_patch(Polygon(corners[:, [a, b]], closed=True, facecolor=to_rgba(COLOURS["plate"], 0.18),
                             edgecolor=COLOURS["plate"], lw=1.8, zorder=3))
    if scene.hopper is not None and b == 1:
        h = scene.hopper
        ax.plot([-0.5 * h.slit, 0.5 * h.slit], [h.y, h.y], color=COLOURS["slit"], lw=2.6, solid_capstyle="butt",
                zorder=4)
    if scene.drag is not None:
        ax.add_patch(_rectangle(scene.drag.lo, scene.drag.hi, a, b, COLOURS["drag"], "--", 1.3))
    stats = scene.statistics
    if stats is not None and stats.y_window is not None and b == 1:
        window_lo, window_hi = lo.copy(), hi.copy()
        sides = walls_span(scene, 0)     # the window spans the channel between its side walls
        if sides is not None:
            window_lo[0], window_hi[0] = sides
        window_lo[1], window_hi[1] = stats.y_window
        ax.add_patch(_rectangle(window_lo, window_hi, a, b, COLOURS["window"], "--", 1.3))
    if stats is not None and stats.slit_y is not None and b == 1 and \
            (scene.hopper is None or abs(stats.slit_y - scene.hopper.y) > 1e-12):
        ax.axhline(stats.slit_y, color=COLOURS["slit"], ls=":", lw=1.0)


def _rectangle(lo, hi, a, b, colour, style, width):
    from matplotlib.patches import Rectangle
    return Rectangle((lo[a], lo[b]), hi[a] - lo[a], hi[b] - lo[b], fill=False, edgecolor=colour, ls=style, lw=width)


def _legend(fig, scene, x, y):
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch
    items = [Patch(facecolor=FIXED_GREY, edgecolor="0.25", label="fixed beads"),
             Line2D([], [], color=COLOURS["box"], ls=":", label="box")]
    if scene is not None:
        items.append(Line2D([], [], color=COLOURS["wall"], lw=1.6, label="plane walls"))
        if scene.segments:
            items.append(Patch(facecolor=COLOURS["plate"], alpha=0.4, edgecolor=COLOURS["plate"],
                               label="plates (segments)"))
        if scene.hopper is not None:
            items.append(Line2D([], [], color=COLOURS["slit"], lw=2.2, label=f"slit ({scene.hopper.slit:g} m wide)"))
        if scene.drag is not None:
            items.append(Line2D([], [], color=COLOURS["drag"], ls="--", label="drag zone (Eq. 18)"))
        if scene.statistics is not None and scene.statistics.y_window is not None:
            items.append(Line2D([], [], color=COLOURS["window"], ls="--", label="statistics window"))
    fig.legend(handles=items, loc="upper left", bbox_to_anchor=(x, y), fontsize=8, frameon=False)


def _colour_bar(fig, ax, norm):
    from matplotlib import colormaps
    from matplotlib.cm import ScalarMappable
    bar = fig.colorbar(ScalarMappable(norm=norm, cmap=colormaps["viridis"]), cax=ax, orientation="horizontal")
    bar.set_label("speed |v| (m/s); fixed beads grey", fontsize=8)
    bar.ax.tick_params(labelsize=7)


def _save(fig, out, dpi) -> Path:
    """PNG written to a temporary name and renamed (a make target is complete or absent)."""
    import matplotlib.pyplot as plt
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    try:
        with written_whole(out, keep_suffix=True) as partial:
            fig.savefig(partial, dpi=dpi)
    finally:
        plt.close(fig)
    return out
