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


TRAINING_PANELS = (
    ("episodic return", ("charts/episodic_return",)),
    ("success rate", ("charts/success_rate",)),
    ("collision rate", ("charts/collision_rate",)),
    ("reward terms (raw, mean per step)", "rewards/"),
    ("reward terms (weighted, mean per step)", "rewards/weighted_"),
    ("SPS (env steps/s)", ("charts/SPS",)),
)
"""The panels of `plot_training_curves`: a title and the scalars.csv columns drawn (a tuple of
names, or a prefix: every column that starts with it, the raw-term panel without the weighted)."""


def _panel_columns(spec, columns) -> list[str]:
    if isinstance(spec, tuple):
        return [c for c in spec if c in columns]
    return [c for c in columns if c.startswith(spec) and not (spec == "rewards/" and
                                                               c.startswith("rewards/weighted_"))]


def plot_training_curves(stages, path, title: str = "") -> dict:
    """Training curves of a run, one colour per stage, against the global step laid end to end
    over the stages (each stage's steps after the last step of the one before; dashed lines at
    the stage boundaries). stages: [(label, {column: [float, ...]})] as logger.read_run gives;
    NaN values (iterations where no episode ended) are left out of a line. Writes the PNG
    atomically; returns {"png", "stages": [{label, rows, first_step, last_step}], "panels"}."""
    import numpy as np

    plt = _plt()
    fig, axes = plt.subplots(2, 3, figsize=(15, 7.5), squeeze=False)
    terms = {name: sorted({c for _, cols in stages for c in _panel_columns(spec, cols)})
             for name, spec in TRAINING_PANELS if not isinstance(spec, tuple)}
    offset, info, labelled = 0.0, [], set()
    for k, (label, cols) in enumerate(stages):
        x = offset + np.asarray(cols["global_step"], float)
        info.append({"label": label, "rows": int(len(x)), "first_step": float(x[0]),
                     "last_step": float(x[-1])})
        for ax, (name, spec) in zip(axes.flat, TRAINING_PANELS):
            for col in _panel_columns(spec, cols):
                y = np.asarray(cols[col], float)
                ok = np.isfinite(y)
                if not ok.any():
                    continue
                if name in terms:  # a colour per term, a line style per stage
                    j = terms[name].index(col)
                    color, ls = f"C{j % 10}", ("-", "--", ":", "-.")[k % 4]
                    key = col.split("/", 1)[1].removeprefix("weighted_")
                    tag = None if (name, key) in labelled else key
                    labelled.add((name, key))
                else:  # a colour per stage
                    color, ls, tag = f"C{k % 10}", "-", label if len(stages) > 1 else None
                ax.plot(x[ok], y[ok], color=color, ls=ls, lw=1.3, label=tag,
                        marker="." if ok.sum() < 20 else None)
        if k + 1 < len(stages):
            for ax in axes.flat:
                ax.axvline(x[-1], color="0.6", ls="--", lw=0.8)
        offset = float(x[-1])
    for ax, (name, _) in zip(axes.flat, TRAINING_PANELS):
        ax.set_title(name, fontsize=10)
        ax.set_xlabel("global step" + (" (stages end to end)" if len(stages) > 1 else ""))
        ax.grid(alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=7)
        if not ax.lines:
            ax.text(0.5, 0.5, "not logged", ha="center", va="center", transform=ax.transAxes, color="0.5")
    for ax in (axes[0][1], axes[0][2]):
        ax.set_ylim(-0.03, 1.03)
    fig.suptitle(title)
    fig.tight_layout()
    png = save_figure(fig, path, dpi=100)
    plt.close(fig)
    return {"png": str(png), "stages": info, "panels": [name for name, _ in TRAINING_PANELS]}


def plot_power_curve(result: dict, path):
    """Trim power over flight speed (physics/power_curve.py's sweep): the powers per kg of the
    converged trims against the species file's published values (a band over the speeds they
    stand for, or a bar at hover), and the trim frequency with the species' range."""
    from taichi_insect.physics.power_curve import curve_arrays

    plt = _plt()
    c = curve_arrays(result)
    fig, (ax, axf) = plt.subplots(2, 1, figsize=(6.4, 6.4), sharex=True)
    for key, label, style in (("perfect_elastic_storage_W_kg", "total, perfect elastic storage", "C0-o"),
                              ("zero_elastic_storage_W_kg", "total, no elastic storage", "C3-o"),
                              ("aerodynamic_W_kg", "aerodynamic", "C2--")):
        ax.plot(c["speed_m_s"], c[key], style, ms=3, label=label)
    for point, colour in zip(result["published"], ("C0", "C3")):
        (v0, v1), (p0, p1) = point["speed_m_s"], point["W_kg"]
        label = f"published, {point['storage']}"
        if v1 > v0 and p1 > p0:
            ax.fill_between([v0, v1], [p0, p0], [p1, p1], color=colour, alpha=0.2, label=label)
        elif v1 > v0:  # one published value over a speed range
            ax.plot([v0, v1], [p0, p0], color=colour, lw=4, alpha=0.35, label=label)
        else:
            ax.errorbar([v0], [0.5 * (p0 + p1)], yerr=[[0.5 * (p1 - p0)]], fmt="s", color=colour, capsize=4,
                        label=f"published, {point['storage']}")
    failed = [r["speed_m_s"] for r in result["rows"] if r["status"] != "converged"]
    for v in failed:
        ax.axvline(v, color="0.6", lw=0.8, ls=":")
    ax.set_ylabel("power (W/kg)")
    ax.set_title(f"{result['species']} ({result['model']}): trim power over speed"
                 + (f"\n(dotted: {len(failed)} speed(s) without a trim)" if failed else ""), fontsize=10)
    ax.legend(fontsize=7)
    lo, hi = result["frequency_range_hz"]
    axf.axhspan(lo, hi, color="0.85", label="species' frequency range")
    axf.plot(c["speed_m_s"], c["frequency_hz"], "k-o", ms=3, label="trim frequency")
    axf.set_ylabel("frequency (Hz)")
    axf.set_xlabel("flight speed (m/s)")
    axf.legend(fontsize=7)
    fig.tight_layout()
    save_figure(fig, path, dpi=110)
    plt.close(fig)
