"""Figures like the paper's Figs. 7 and 9-14 (matplotlib, Agg backend)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from space_capture.envs.model import PhysicalParameters, load_model
from space_capture.rotations import euler321_to_matrix, quat_to_matrix

Q_LABELS = (r"$\phi_s$", r"$\theta_s$", r"$\psi_s$", r"$\theta_1$", r"$\theta_2$")
_PARAMS: PhysicalParameters | None = None


def _params() -> PhysicalParameters:
    global _PARAMS
    if _PARAMS is None:
        _PARAMS = PhysicalParameters.from_model(load_model(scene=False))
    return _PARAMS


def arm_points(q) -> np.ndarray:
    """Servicer centre, joint 1, joint 2 and end-effector in N (eqs. 1-2) [m], (4, 3)."""
    from space_capture.envs.paper_dynamics import PaperDynamics

    return PaperDynamics(_params()).frame_points(np.asarray(q, dtype=float))


def _cube_edges(centre, R, h):
    corners = np.array([[x, y, z] for x in (-h, h) for y in (-h, h) for z in (-h, h)])
    world = centre + corners @ R.T
    for i in range(8):
        for j in range(i + 1, 8):
            if np.count_nonzero(corners[i] != corners[j]) == 1:
                yield world[[i, j]]


def plot_motion(result, path: Path, snapshots: int = 6) -> Path:
    """3-D snapshots of the arm and the target (Figs. 9 and 13)."""
    p = _params()
    fig = plt.figure(figsize=(7, 6))
    ax = fig.add_subplot(projection="3d")
    idx = np.linspace(0, len(result.t) - 1, snapshots).round().astype(int)
    colours = plt.cm.viridis(np.linspace(0, 1, snapshots))
    for k, c in zip(idx, colours, strict=True):
        centre = _base_at(result, k)
        pts = arm_points(result.q[k]) + centre
        ax.plot(*pts[1:].T, "-o", color=c, lw=2, ms=3, label=f"t = {result.t[k]:.1f} s")
        for edge in _cube_edges(p.target_position, quat_to_matrix(result.target_quat[k]), p.rho[3]):
            ax.plot(*edge.T, color=c, lw=0.6, alpha=0.6)
        for edge in _cube_edges(centre, euler321_to_matrix(result.q[k][:3]), p.rho[0]):
            ax.plot(*edge.T, color=c, lw=0.4, alpha=0.3)
    ax.plot(*result.capture_pos.T, "r--", lw=1, label="capture point")
    ax.plot(*result.ee_pos.T, "k:", lw=1, label="end-effector")
    ax.set(xlabel="x [m]", ylabel="y [m]", zlabel="z [m]", title=f"{result.controller} on {result.scenario}: motion")
    ax.set_box_aspect((1, 1, 1))
    lim = np.array([[-0.8, 3.2], [-2.0, 2.0], [-1.5, 2.5]])
    ax.set_xlim(*lim[0]), ax.set_ylim(*lim[1]), ax.set_zlim(*lim[2])
    ax.legend(fontsize=7, loc="upper left")
    return _save(fig, path)


def _base_at(result, k: int) -> np.ndarray:
    """The servicer centre at sample k [m]: the origin on the fixed base."""
    base = getattr(result, "base_pos", None)
    return np.zeros(3) if base is None else base[k]


def plot_base_drift(result, path: Path) -> Path:
    """The free-floating base's drift: the servicer centre's coordinates and distance from
    its start against time, and its path seen from above (x-y) and from the side (x-z)."""
    r = np.asarray(result.base_pos) * 100.0  # [cm]
    fig, (a0, a1) = plt.subplots(1, 2, figsize=(10, 4))
    for i, lab in enumerate("xyz"):
        a0.plot(result.t, r[:, i] - r[0, i], label=f"{lab}")
    a0.plot(result.t, np.linalg.norm(r - r[0], axis=1), "k--", label="|r - r(0)|")
    a0.set(
        xlabel="t [s]",
        ylabel="servicer centre - start [cm]",
        title=f"{result.controller} on {result.scenario}: base drift",
    )
    a0.legend(fontsize=8)
    a1.plot(r[:, 0], r[:, 1], label="x-y (from above)")
    a1.plot(r[:, 0], r[:, 2], label="x-z (from the side)")
    a1.plot([r[0, 0]], [r[0, 1]], "ko", ms=4, label="start")
    a1.set(xlabel="x [cm]", ylabel="y or z [cm]", title="path of the servicer centre")
    a1.set_aspect("equal", adjustable="datalim")
    a1.legend(fontsize=8)
    return _save(fig, path)


def plot_states(result, path: Path) -> Path:
    """State history q and qdot (Fig. 10)."""
    fig, axes = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
    for i, lab in enumerate(Q_LABELS):
        axes[0].plot(result.t, result.q[:, i], label=lab)
        axes[1].plot(result.t, result.qdot[:, i], label=lab)
    axes[0].set(ylabel="q [rad]", title=f"{result.controller} on {result.scenario}: states")
    axes[1].set(ylabel=r"$\dot q$ [rad/s]", xlabel="t [s]")
    axes[0].legend(ncol=5, fontsize=8)
    return _save(fig, path)


def plot_errors(results, path: Path) -> Path:
    """Tracking error of several controllers on one scenario (Figs. 11 and 14a)."""
    fig, axes = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
    for r in results:
        axes[0].semilogy(r.t, np.maximum(r.error, 1e-6), label=r.controller)
        for k, comp in enumerate("xyz"):
            axes[1].plot(r.t, r.error_vec[:, k], label=f"{r.controller} e_{comp}", ls=("-", "--", ":")[k])
    axes[0].set(ylabel="|e| [m]", title=f"tracking error on {results[0].scenario}")
    axes[1].set(ylabel="e [m]", xlabel="t [s]")
    axes[0].axhline(0.02, color="grey", lw=0.8, ls="--")
    axes[0].legend()
    axes[1].legend(ncol=2, fontsize=7)
    return _save(fig, path)


def plot_torques(result, path: Path) -> Path:
    """Control torques (Figs. 12 and 14b)."""
    fig, ax = plt.subplots(figsize=(7, 4))
    t = result.t[: len(result.tau)]
    for i, lab in enumerate(Q_LABELS):
        ax.step(t, result.tau[:, i], where="post", label=r"$\tau$ " + lab)
    ax.set(
        xlabel="t [s]",
        ylabel=r"$\tau$ [N m]",
        title=f"{result.controller} on {result.scenario}: torques, J = {result.J:.1f}",
    )
    ax.legend(ncol=5, fontsize=8)
    return _save(fig, path)


_PHASE_COLOURS = {
    "hold": "#9e9e9e",
    "transfer": "#42a5f5",
    "align": "#26c6da",
    "dock": "#ffa726",
    "track": "#66bb6a",
    "retreat": "#ab47bc",
    "withdraw": "#8d6e63",
    "direct": "#ef5350",
}


def _window_geometry(result):
    """Distance to the servicer centre [m] and facing angle [rad] of the run's capture point."""
    from space_capture.envs.window import geometry

    normals = np.array([quat_to_matrix(q)[:, 2] for q in result.target_quat])
    return geometry(result.capture_pos, normals)


def plot_capture_timeline(result, path: Path) -> Path:
    """Capture timeline of a planned run: reach, facing, window, phase, tracking error."""
    from space_capture.envs.window import WindowSpec

    spec, reach = WindowSpec(), _params().reach
    dist, facing = _window_geometry(result)
    fig, axes = plt.subplots(4, 1, figsize=(8, 8), sharex=True, gridspec_kw={"height_ratios": [2, 2, 0.6, 2]})
    t = result.t
    axes[0].plot(t, dist, label="capture point from servicer centre")
    axes[0].axhline(spec.reach_fraction * reach, color="k", ls="--", lw=0.8, label="reach margin")
    axes[0].set(
        ylabel="distance [m]", title=f"{result.controller} ({result.trajectory}) on {result.scenario}: capture timeline"
    )
    axes[1].plot(t, np.degrees(facing), label="facing angle")
    axes[1].axhline(np.degrees(spec.max_facing), color="k", ls="--", lw=0.8, label="max facing")
    axes[1].set(ylabel="facing [deg]")
    windows = {w for w in result.window if w is not None}
    for ax in (axes[0], axes[1], axes[3]):
        for lo, hi in windows:
            ax.axvspan(lo, hi, color="#66bb6a", alpha=0.12)
    steps = t[1 : len(result.phase) + 1]
    for k, ph in enumerate(result.phase):
        axes[2].axvspan(steps[k] - result.t[1] + result.t[0], steps[k], color=_PHASE_COLOURS.get(ph, "w"))
    axes[2].set(yticks=[], ylabel="phase")
    handles = [plt.Rectangle((0, 0), 1, 1, color=c) for c in _PHASE_COLOURS.values()]
    axes[2].legend(
        handles, list(_PHASE_COLOURS), ncol=7, fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.1), frameon=False
    )
    axes[3].semilogy(t, np.maximum(result.error, 1e-6), label="|x_C - x_e|")
    if result.x_d is not None:
        n = len(result.x_d)  # the reference commanded at t_k against the arm at t_k
        axes[3].semilogy(
            t[:n],
            np.maximum(np.linalg.norm(result.x_d - result.ee_pos[:n], axis=1), 1e-6),
            label="|x_d - x_e| (reference)",
            lw=0.8,
        )
    axes[3].axhline(0.02, color="grey", ls="--", lw=0.8)
    if result.capture_time_s is not None:
        for ax in axes:
            ax.axvline(result.capture_time_s, color="g", lw=1.2)
    axes[3].set(ylabel="error [m]", xlabel="t [s]")
    for ax in (axes[0], axes[1], axes[3]):
        ax.legend(fontsize=7, loc="upper right")
    return _save(fig, path)


def plot_envelope(results, verdicts, path: Path) -> Path:
    """One row per tumble: the oracle's earliest window and each controller's capture time or
    failure (a capture may come in a later window)."""
    names = list(dict.fromkeys(r.scenario for r in results))
    ctrls = list(dict.fromkeys(r.controller for r in results))
    fig, ax = plt.subplots(figsize=(8, max(3.0, 0.12 * len(names) + 1.5)))
    colours = {"clear": "#66bb6a", "marginal": "#ffca28"}
    markers = ("o", "s", "^", "D")
    for row, name in enumerate(names):
        v = verdicts[name]
        if v.window is not None:
            ax.barh(
                row, v.window.close - v.window.open, left=v.window.open, height=0.7, color=colours[v.label], alpha=0.6
            )
    for c, (ctrl, mk) in enumerate(zip(ctrls, markers, strict=False)):
        off = (c - (len(ctrls) - 1) / 2) * 0.25
        for r in (r for r in results if r.controller == ctrl):
            row = names.index(r.scenario)
            if r.captured:
                ax.plot(r.capture_time_s, row + off, mk, color="k", ms=3.5)
            elif r.failed:
                ax.plot(r.t[-1], row + off, "x", color="r", ms=5)
        ax.plot([], [], mk, color="k", ms=4, label=f"{ctrl}: captured")
    ax.plot([], [], "x", color="r", label="collision / limit / divergence")
    for lab, col in colours.items():
        ax.add_patch(plt.Rectangle((0, -10), 0, 0, color=col, alpha=0.6, label=f"{lab}: earliest window (oracle)"))
    ax.set(xlabel="t [s]", ylabel="tumble", ylim=(-1, len(names)), title=f"tumbling envelope: {len(names)} tumbles")
    ax.legend(fontsize=7, loc="upper right")
    return _save(fig, path)


def plot_fis(lam, path: Path) -> Path:
    """MFs of both FISs and their rule tables (Fig. 7, Tables 1-2)."""
    from space_capture.controllers.fis import UNIVERSE, systems_from_lambda
    from space_capture.controllers.genes import LEVELS

    fig, axes = plt.subplots(2, 4, figsize=(14, 6))
    x = np.linspace(*UNIVERSE, 401)
    names = (("angle", "rate", "p output"), ("distance", "velocity", "w output"))
    for row, (fis, labels) in enumerate(zip(systems_from_lambda(lam), names, strict=True)):
        for col, (mfs, lab) in enumerate(zip((fis.in1, fis.in2, fis.out), labels, strict=True)):
            mu = mfs(x)
            for k, level in enumerate(LEVELS):
                axes[row, col].plot(x, mu[:, k], label=level)
            axes[row, col].set(title=f"{fis.name}: {lab}", xlabel="normalised value")
            axes[row, col].legend(fontsize=8)
        ax = axes[row, 3]
        ax.imshow(fis.rules, cmap="viridis", vmin=0, vmax=2)
        for (i, j), v in np.ndenumerate(fis.rules):
            ax.text(j, i, LEVELS[v], ha="center", va="center", color="w")
        ax.set(
            xticks=range(3),
            yticks=range(3),
            xticklabels=LEVELS,
            yticklabels=LEVELS,
            xlabel=labels[1],
            ylabel=labels[0],
            title=f"{fis.name} rules",
        )
    return _save(fig, path)


def _save(fig, path: Path) -> Path:
    from space_capture.fileio import atomic_path

    path = Path(path)
    try:
        fig.tight_layout()
        with atomic_path(path, "figure") as tmp:  # renamed over path once complete
            fig.savefig(tmp, dpi=110, format=path.suffix.lstrip(".").lower() or "png")
    finally:
        plt.close(fig)
    return path
