"""Drawing the crowdsensing scene with matplotlib (Fig. 1 of the paper, and ``render_mode="rgb_array"``).

:func:`draw_scene` draws one environment's state on a matplotlib ``Axes``: the area, the users
(filled when scheduled, hollow when not), the UAVs coloured by altitude with their altitude written
beside them, and a line from every scheduled user to its UAV. :func:`draw_env` reads that state
from a :class:`~mcs.envs.vector_env.VectorUAVMCS` (or any object with a ``vector`` attribute holding one).
:func:`render_rgb_array` returns the picture as an ``(H, W, 3)`` uint8 array; it uses an
off-screen Agg canvas and never touches pyplot's global state.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import numpy as np
from matplotlib.animation import FuncAnimation, PillowWriter
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import LineCollection
from matplotlib.colors import Normalize
from matplotlib.figure import Figure
from matplotlib.patches import Rectangle

from mcs.envs.evaluate import play, scenario_for
from mcs.envs.vector_env import VectorUAVMCS
from mcs.model.config import ScenarioConfig

ALTITUDE_CMAP = "viridis"


def draw_scene(
    ax,
    cfg: ScenarioConfig,
    user_xy: np.ndarray,
    uav_xyz: np.ndarray,
    association: np.ndarray | None = None,
    *,
    title: str | None = None,
    colorbar: bool = True,
    label_uavs: bool = True,
):
    """Draw users ``(K, 2)``, UAVs ``(U, 3)`` and associations ``(K,)`` (-1 = none) on ``ax``.

    Returns the scatter artist of the UAVs (its colours encode the altitude).
    """
    user_xy = np.asarray(user_xy, dtype=np.float64)
    uav_xyz = np.asarray(uav_xyz, dtype=np.float64)
    if user_xy.ndim != 2 or user_xy.shape[1] != 2:
        raise ValueError(f"user_xy must have shape (K, 2), got {user_xy.shape}")
    if uav_xyz.ndim != 2 or uav_xyz.shape[1] != 3:
        raise ValueError(f"uav_xyz must have shape (U, 3), got {uav_xyz.shape}")
    if association is None:
        association = np.full(len(user_xy), -1)
    association = np.asarray(association)
    if association.shape != (len(user_xy),):
        raise ValueError(f"association must have shape ({len(user_xy)},), got {association.shape}")
    ax.add_patch(
        Rectangle((0.0, 0.0), cfg.area_x_m, cfg.area_y_m, fill=False, edgecolor="0.3", linestyle="--", lw=1.0)
    )
    scheduled = association >= 0
    # association lines: user -> the horizontal position of its UAV
    segments = np.stack([user_xy[scheduled], uav_xyz[association[scheduled], :2]], axis=1)  # (n, 2, 2)
    ax.add_collection(LineCollection(segments, colors="tab:blue", linewidths=0.8, alpha=0.6))
    ax.scatter(user_xy[scheduled, 0], user_xy[scheduled, 1], s=22, color="tab:blue", label="user (scheduled)")
    ax.scatter(
        user_xy[~scheduled, 0],
        user_xy[~scheduled, 1],
        s=22,
        facecolors="none",
        edgecolors="tab:blue",
        label="user (not scheduled)",
    )
    norm = Normalize(cfg.altitude_min_m, cfg.altitude_max_m)
    uavs = ax.scatter(
        uav_xyz[:, 0],
        uav_xyz[:, 1],
        c=uav_xyz[:, 2],
        cmap=ALTITUDE_CMAP,
        norm=norm,
        marker="^",
        s=110,
        edgecolors="k",
        linewidths=0.8,
        label="UAV",
        zorder=3,
    )
    if label_uavs:
        for u, (x, y, z) in enumerate(uav_xyz):
            ax.annotate(f"uav_{u}\n{z:.0f} m", (x, y), xytext=(6, 6), textcoords="offset points", fontsize=7)
    if colorbar:
        ax.figure.colorbar(uavs, ax=ax, label="UAV altitude (m)", fraction=0.046, pad=0.04)
    margin = 0.04 * max(cfg.area_x_m, cfg.area_y_m)
    ax.set_xlim(-margin, cfg.area_x_m + margin)
    ax.set_ylim(-margin, cfg.area_y_m + margin)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    if title is not None:
        ax.set_title(title)
    ax.legend(loc="upper right", fontsize=7, framealpha=0.8)
    return uavs


def draw_env(ax, env, index: int = 0, **kwargs):
    """Draw environment ``index`` of a ``VectorUAVMCS`` (or of a view with a ``vector`` attribute)."""
    vector = getattr(env, "vector", env)
    if getattr(vector, "_needs_reset", True):
        raise RuntimeError("call reset() before drawing the environment")
    kwargs.setdefault("title", f"slot {vector.slot} of {vector.cfg.num_slots}")
    return draw_scene(
        ax,
        vector.cfg,
        vector.user_position[index],
        vector.uav_position[index],
        vector.association[index],
        **kwargs,
    )


def render_rgb_array(
    cfg: ScenarioConfig,
    user_xy: np.ndarray,
    uav_xyz: np.ndarray,
    association: np.ndarray | None = None,
    *,
    width_px: int = 480,
    height_px: int = 400,
    dpi: int = 80,
    **kwargs,
) -> np.ndarray:
    """The scene as an ``(height_px, width_px, 3)`` uint8 RGB array (off-screen Agg canvas)."""
    fig = Figure(figsize=(width_px / dpi, height_px / dpi), dpi=dpi)
    canvas = FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    draw_scene(ax, cfg, user_xy, uav_xyz, association, **kwargs)
    fig.tight_layout()
    canvas.draw()
    image = np.asarray(canvas.buffer_rgba())[..., :3].copy()
    fig.clear()
    return image


def render_env(env, index: int = 0, **kwargs) -> np.ndarray:
    """:func:`render_rgb_array` of environment ``index`` of a ``VectorUAVMCS`` (or a view of one)."""
    vector = getattr(env, "vector", env)
    if getattr(vector, "_needs_reset", True):
        raise RuntimeError("call reset() before rendering the environment")
    kwargs.setdefault("title", f"slot {vector.slot} of {vector.cfg.num_slots}")
    return render_rgb_array(
        vector.cfg,
        vector.user_position[index],
        vector.uav_position[index],
        vector.association[index],
        **kwargs,
    )


def episode_trace(policy, cfg: ScenarioConfig | None = None, seed: int = 10_000) -> dict:
    """One episode of ``policy`` (its mean action), slot by slot: ``user_xy (N + 1, K, 2)`` and
    ``uav_xyz (N + 1, U, 3)`` (the positions at the start of every slot and after the last one),
    ``association (N, K)`` (-1 = not scheduled) and ``processed_mbit (N,)``. ``cfg``: the policy's own
    scenario by default (:func:`mcs.envs.evaluate.scenario_for`); ``seed``: the episode's stream (the first
    validation episode by default)."""
    cfg = scenario_for(policy, cfg)
    env = VectorUAVMCS(cfg, num_envs=1, seed=seed)
    user_obs, uav_obs = env.reset(seed=seed)
    users, uavs, association, processed = [env.user_position[0].copy()], [env.uav_position[0].copy()], [], []
    for slot in play(policy, env, user_obs, uav_obs):
        step = slot.step
        users.append(env.user_position[0].copy())
        uavs.append(env.uav_position[0].copy())
        association.append(step.info["association"][0].copy())
        processed.append(float(step.info["processed_mbit"][0]))
    return {
        "cfg": cfg,
        "user_xy": np.array(users),
        "uav_xyz": np.array(uavs),
        "association": np.array(association),
        "processed_mbit": np.array(processed),
    }


def draw_trajectories(ax, trace: dict, slot: int | None = None, title: str | None = None):
    """An episode of :func:`episode_trace` on ``ax``: every UAV's path (a line) and every user's (a
    thin one) up to ``slot`` (default: the whole episode), and the scene at that slot (users, UAVs
    coloured by altitude, the associations of the slot before it)."""
    cfg, users, uavs = trace["cfg"], trace["user_xy"], trace["uav_xyz"]
    last = len(trace["association"]) if slot is None else int(slot)
    if not 0 <= last <= len(trace["association"]):
        raise ValueError(f"slot must lie in [0, {len(trace['association'])}], got {slot!r}")
    for k in range(users.shape[1]):
        ax.plot(users[: last + 1, k, 0], users[: last + 1, k, 1], color="tab:blue", lw=0.5, alpha=0.4)
    for u in range(uavs.shape[1]):
        ax.plot(uavs[: last + 1, u, 0], uavs[: last + 1, u, 1], color="k", lw=1.2, alpha=0.7)
    association = trace["association"][last - 1] if last > 0 else None
    done = float(trace["processed_mbit"][:last].sum())
    return draw_scene(
        ax,
        cfg,
        users[last],
        uavs[last],
        association,
        colorbar=False,
        title=title or f"after slot {last} of {cfg.num_slots}: {done:.0f} Mbit processed",
    )


def save_trajectories(trace: dict, out) -> None:
    """The episode as a picture (``.png``: the whole episode) or an animation (``.gif``: one frame per
    slot, matplotlib's Pillow writer), written atomically to ``out``."""
    out = Path(out)
    if out.suffix not in (".png", ".gif"):
        raise ValueError(f"out must end in .png or .gif, got {out.name!r}")
    fig = Figure(figsize=(6.4, 5.6), dpi=90)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    out.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=out.parent, prefix=f".{out.name}.", suffix=out.suffix)
    os.close(fd)
    try:
        if out.suffix == ".png":
            draw_trajectories(ax, trace)
            fig.tight_layout()
            fig.savefig(tmp)
        else:

            def frame(n):
                ax.clear()
                draw_trajectories(ax, trace, slot=n)

            FuncAnimation(fig, frame, frames=len(trace["association"]) + 1).save(
                tmp, writer=PillowWriter(fps=3)
            )
        os.replace(tmp, out)
    finally:
        Path(tmp).unlink(missing_ok=True)
