"""Figures written to PNG with matplotlib's headless Agg backend (no GUI)."""

from __future__ import annotations

import os

from taichi_insect.atomic import save_figure

os.environ.setdefault("MPLBACKEND", "Agg")


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_wingbeat_fit(fits: dict, path, title=""):
    """Mean cycle with its SD band (dotted, shaded) and the Fourier fit (paper Fig 4)."""
    plt = _plt()
    fig, axes = plt.subplots(1, len(fits), figsize=(4.2 * len(fits), 3.4), squeeze=False)
    for ax, (name, fit) in zip(axes[0], fits.items()):
        g = fit.phase_grid
        ax.fill_between(g, fit.mean_deg - fit.sd_deg, fit.mean_deg + fit.sd_deg, color="C0", alpha=0.25,
                        label="data mean +/- SD")
        ax.plot(g, fit.mean_deg, "C0:", lw=2)
        ax.plot(g, fit.evaluate(g), "C3-", lw=1.5, label=f"{len(fit.a)}-harmonic fit")
        ax.set_title(f"{name} (RMSE {fit.rmse_deg:.2f} deg)")
        ax.set_xlabel("phase (wingbeats)")
        ax.set_ylabel("angle (deg)")
    axes[0][0].legend(fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    save_figure(fig, path, dpi=110)
    plt.close(fig)


def plot_kinematics(traces: dict, path, title=""):
    """Angles over time for several labelled traces (dict label -> trace of kinematics.trace)."""
    import numpy as np

    plt = _plt()
    names = ("stroke", "deviation", "rotation")
    fig, axes = plt.subplots(4, 1, figsize=(8, 8), sharex=True)
    for label, tr in traces.items():
        t_ms = tr["time"] * 1e3
        for k in range(3):
            axes[k].plot(t_ms, np.degrees(tr["angle"][:, k]), label=label)
        axes[3].plot(t_ms, np.degrees(tr["amp"]), label=label)
    for k, n in enumerate(names):
        axes[k].set_ylabel(f"{n} (deg)")
    axes[3].set_ylabel("amplitude A (deg)")
    axes[3].set_xlabel("time (ms)")
    axes[0].legend(fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    save_figure(fig, path, dpi=110)
    plt.close(fig)
