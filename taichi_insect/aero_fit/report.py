"""Table II analog (markdown), JSON summary, held-out CSV and PNG of a fit-aero run."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np

from taichi_insect import jsonio
from taichi_insect.aero_fit.dataset import ForceCase
from taichi_insect.atomic import save_figure, write_atomically, write_text

MODEL_ROWS = ("qs", "qs_am", "full", "qsm")
FIXED_ROWS = ("seed_paper", "dickinson_1999")
DIAG_ROWS = ("full_am_fitted", "qsm_no_rotational", "qsm_no_added_mass", "qsm_no_speed_split")
QSM_ROWS = ("qsm", "qsm_no_rotational", "qsm_no_added_mass", "qsm_no_speed_split")


def _fmt(x, p=3):
    if x is None or not math.isfinite(x):  # not given, or undefined (NaN: no reference to compare)
        return "-"
    return f"{x:.{p}g}" if abs(x) < 1e-3 or abs(x) >= 1e4 else f"{x:.{p}f}"


def json_ready(value):
    """`jsonio.json_ready`: NaN and inf (undefined metrics, such as the R^2 of a constant
    component) become None (null)."""
    return jsonio.json_ready(value)


def dumps_strict(value, **kwargs) -> str:
    """`jsonio.dumps`: always strict JSON."""
    return jsonio.dumps(value, **kwargs)


def safe_file_stem(name, fallback="case", max_chars=100) -> str:
    """`name` (a case or species name) as a file stem that stays inside its output folder: every
    character but letters, digits, '-', '_' and '.' becomes '_' (no path separators), leading
    dots are dropped (no '..', no hidden file), at most `max_chars` long, `fallback` if empty."""
    stem = re.sub(r"[^A-Za-z0-9._-]", "_", str(name)).lstrip(".")[:max_chars]
    return stem or fallback


def summary(case: ForceCase, rows: dict, settings: dict) -> dict:
    """JSON-ready summary (no time series)."""
    out = {"dataset": case.name, "source": case.meta.get("source"), "train": case.train, "test": case.test,
           "wings": [w.name for w in case.wings], "n_elements": int(len(case.elements.r)),
           "force_unit_mN": case.force_unit_N() * 1e3 if case.scale else None, "settings": settings,
           "variants": {}}
    for name, r in rows.items():
        d = {k: v for k, v in r.items() if k not in ("pred_force", "pred_moment", "pso_history")}
        out["variants"][name] = d
    return out


def table_markdown(case: ForceCase, rows: dict) -> str:
    wings = [w.name for w in case.wings]
    head = ("| set | C_Pa | C_D0 | C_r | train MSE | held-out MSE | held-out MSE (mN^2) | "
            + " | ".join(f"norm. error {w}" for w in wings)
            + " | " + " | ".join(f"R^2 x/y/z {w}" for w in wings)
            + " | mean Fz model / CFD | PSO / LS - 1 | held-out floor " + "/".join(wings) + " |")
    sep = "|" + "---|" * (head.count("|") - 1)
    lines = [f"Table II analog: {case.name}, fit on t in [{case.train[0]:g}, {case.train[1]:g}), "
             f"held out t in [{case.test[0]:g}, {case.test[1]:g}); MSE of Eq 9 (non-dimensional "
             f"per wing, time-weighted), normalised error = L2 of |F_model - F_cfd| / L2 of |F_cfd| "
             "over the held-out wingbeat. Held-out floor: the normalised error of the coefficients that "
             "minimise Eq 9 on the held-out wingbeat itself, the best that model form can do there.",
             "", head, sep]
    for group in (MODEL_ROWS, FIXED_ROWS, DIAG_ROWS):
        for name in group:
            if name not in rows:
                continue
            r = rows[name]
            c = r["coefficients"]
            te = r["test"]
            cr = c.get("C_r")
            label = name + (f" (C_am = {c['C_am']:.3f})" if "C_am" in c else "")
            if name in FIXED_ROWS:
                label += " [fixed, full model]"
            if name == "full_am_fitted":
                label += " [full model, C_am fitted too]"
            if name in QSM_ROWS:
                label += " [15-term model, coefficients below]" if name == "qsm" else " [qsm ablation]"
            cells = [label, _fmt(c.get("C_Pa")), _fmt(c.get("C_D0")) if "C_Pa" in c else "-",
                     "-" if cr is None else _fmt(cr),
                     _fmt(r["train_mse"], 4), _fmt(r["test_mse"], 4), _fmt(r["test_mse_mN2"], 4)]
            cells += [_fmt(x) for x in te["nerr"]]
            cells += ["/".join(f"{v:.2f}" if math.isfinite(v) else "-" for v in r2) for r2 in te["r2"]]
            cells.append(f"{np.mean(te['mean_fz_model']):.3f} / {np.mean(te['mean_fz_ref']):.3f}")
            cells.append(f"{r['pso_over_ls']:.1e}" if "pso_over_ls" in r else "-")
            floor = r.get("heldout_floor")
            cells.append("/".join(_fmt(x) for x in floor["nerr"]) if floor else "-")
            lines.append("| " + " | ".join(cells) + " |")
    mom = ", ".join(f"{n}: " + "/".join(f"{x:.3f}" for x in rows[n]["test"]["moment_nerr"])
                    for n in (*MODEL_ROWS, *FIXED_ROWS, *DIAG_ROWS)
                    if n in rows and rows[n]["test"]["moment_nerr"])
    if mom:
        lines += ["", f"Held-out normalised moment error (about the body centre, {'/'.join(wings)}): {mom}."]
    lines += qsm_markdown(case, rows)
    return "\n".join(lines) + "\n"


def qsm_markdown(case: ForceCase, rows: dict) -> list:
    """The qsm rows' coefficients (bounded fit = PSO, and unconstrained least squares), their
    held-out errors both ways, and the half-stroke cross-validation."""
    from taichi_insect.physics import qsm

    present = [n for n in QSM_ROWS if n in rows]
    if not present:
        return []
    wings = "/".join(w.name for w in case.wings)
    out = ["", "qsm coefficients (taichi_insect/physics/qsm.py; bounds keep each physically signed). "
           "PSO within the bounds; LS = unconstrained least squares on the fit window.", "",
           "| coefficient | bounds | " + " | ".join(f"{n} PSO | {n} LS" for n in present) + " |",
           "|---|---|" + "---|---|" * len(present)]
    for t in qsm.TERMS:
        cells = [t.name, f"[{t.lo:g}, {t.hi:g}]"]
        for n in present:
            c, ls = rows[n]["coefficients"], rows[n].get("ls", {})
            cells += [_fmt(c[t.name]) if t.name in c else "-", _fmt(ls[t.name]) if t.name in ls else "-"]
        out.append("| " + " | ".join(cells) + " |")
    out += ["", f"| qsm variant | held-out error {wings} (bounded) | unconstrained | floor bounded / "
            "unconstrained | fit downstrokes: down / up | fit upstrokes: up / down |",
            "|---|---|---|---|---|---|"]
    for n in present:
        r = rows[n]
        hs, fl = r["half_strokes"], r["heldout_floor"]
        j = lambda xs: "/".join(_fmt(x) for x in xs)  # noqa: E731
        out.append(f"| {n} | {j(r['test']['nerr'])} | {j(r['unconstrained_test_nerr'])} | {j(fl['nerr'])} / "
                   f"{j(fl['unconstrained_nerr'])} | {j(hs['down_to_up']['fit_nerr'])} / "
                   f"{j(hs['down_to_up']['test_nerr'])} | {j(hs['up_to_down']['fit_nerr'])} / "
                   f"{j(hs['up_to_down']['test_nerr'])} |")
    alpha = rows[present[0]]["half_strokes"]["alpha_deg_at_70_percent_span"]
    out += ["", "Angle of attack at 70 % span, 10/50/90th percentiles (deg): downstrokes "
            + "/".join(f"{alpha['down'][k]:.1f}" for k in ("p10", "p50", "p90")) + ", upstrokes "
            + "/".join(f"{alpha['up'][k]:.1f}" for k in ("p10", "p50", "p90"))
            + ": a fit on one half extrapolates the lift and drag curves on the other."]
    return out


def write_csv(path, case: ForceCase, rows: dict):
    """Held-out time series: time, then per wing the reference and each set's Fx..Mz."""
    mask = case.window("test")
    names, cols = ["time"], [case.t[mask]]
    comps = ("Fx", "Fy", "Fz", "Mx", "My", "Mz")
    for i, w in enumerate(case.wings):
        mom = w.moment if w.moment is not None else np.full_like(w.force, np.nan)
        ref = np.concatenate([w.force, mom], 1)
        for j, c in enumerate(comps):
            names.append(f"{w.name}_cfd_{c}")
            cols.append(ref[mask, j])
        for name, r in rows.items():
            pred = np.concatenate([r["pred_force"][i], r["pred_moment"][i]], 1)
            for j, c in enumerate(comps):
                names.append(f"{w.name}_{name}_{c}")
                cols.append(pred[mask, j])
    write_atomically(path, lambda fh: np.savetxt(fh, np.stack(cols, 1), delimiter=",", header=",".join(names),
                                                 comments="", fmt="%.8g"))


def write_png(path, case: ForceCase, rows: dict):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    mask = case.window("test")
    t = case.t[mask]
    comps = (("Fx", 0, False), ("Fz", 2, False), ("Mx", 0, True), ("My", 1, True), ("Mz", 2, True))
    fig, axes = plt.subplots(len(comps), len(case.wings), figsize=(6 * len(case.wings), 11), sharex=True,
                             squeeze=False)
    for i, w in enumerate(case.wings):
        for k, (label, j, is_m) in enumerate(comps):
            ax = axes[k, i]
            ref = w.moment if is_m else w.force
            if ref is not None:
                ax.plot(t, ref[mask, j], "k", lw=2, label="CFD")
            for name in (*MODEL_ROWS, "seed_paper", "full_am_fitted"):
                if name in rows:
                    pred = rows[name]["pred_moment" if is_m else "pred_force"][i]
                    dashed = name in ("full_am_fitted", "seed_paper")
                    ax.plot(t, pred[mask, j], lw=1, ls="--" if dashed else "-", label=name)
            ax.set_ylabel(label + (" (about body centre)" if is_m else ""))
            ax.grid(alpha=0.3)
            if k == 0:
                ax.set_title(f"{w.name} wing, held-out wingbeat (global frame)")
        axes[-1, i].set_xlabel("time (wingbeats)")
    axes[0, 0].legend(fontsize=7)
    fig.tight_layout()
    save_figure(fig, path, dpi=90)
    plt.close(fig)


def write_curves_png(path, rows: dict):
    """The fitted qsm lift and drag curves against Dickinson, Lehmann & Sane 1999's robofly fits
    (their Eqs: C_L = 0.225 + 1.58 sin(2.13 a - 7.20 deg), C_D = 1.92 - 1.55 cos(2.04 a - 9.82 deg))
    and the paper-form curves of the `full` fit."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from taichi_insect.physics import qsm

    a_deg = np.linspace(0.0, 90.0, 181)
    a = np.radians(a_deg)
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    robofly = (0.225 + 1.58 * np.sin(np.radians(2.13 * a_deg - 7.20)),
               1.92 - 1.55 * np.cos(np.radians(2.04 * a_deg - 9.82)))
    for ax, k, label in ((axes[0], 0, "C_L"), (axes[1], 1, "C_D")):
        ax.plot(a_deg, robofly[k], "k", lw=2, label="Dickinson et al. 1999 (robofly)")
        for name in QSM_ROWS:
            if name in rows and "C_L0" in rows[name]["coefficients"]:
                ax.plot(a_deg, qsm.curves(rows[name]["coefficients"], a)[k],
                        label=f"{name} (bounded fit)")
        if "qsm" in rows:
            ax.plot(a_deg, qsm.curves(rows["qsm"]["ls"], a)[k], ":", label="qsm (unconstrained LS)")
        if "full" in rows:
            c = rows["full"]["coefficients"]
            paper = qsm.paper_equivalent(c["C_Pa"], c["C_D0"], c["C_r"])
            ax.plot(a_deg, qsm.curves(paper, a)[k], "--", label="full (paper form, fitted)")
        ax.set_xlabel("angle of attack (deg)")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    save_figure(fig, path, dpi=90)
    plt.close(fig)


def write_all(out_dir, case: ForceCase, rows: dict, settings: dict) -> dict:
    """Write table.md, fit.json (strict JSON: undefined values are null), heldout.csv, heldout.png
    under out_dir, named after `safe_file_stem(case.name)`; return the paths."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    stem = safe_file_stem(case.name)
    paths = {"markdown": out / f"{stem}_table2.md", "json": out / f"{stem}_fit.json",
             "csv": out / f"{stem}_heldout.csv", "png": out / f"{stem}_heldout.png"}
    write_text(paths["markdown"], table_markdown(case, rows))
    write_text(paths["json"], dumps_strict(summary(case, rows, settings), indent=1))
    write_csv(paths["csv"], case, rows)
    write_png(paths["png"], case, rows)
    if "qsm" in rows:
        paths["curves_png"] = out / f"{stem}_qsm_curves.png"
        write_curves_png(paths["curves_png"], rows)
    return {k: str(v) for k, v in paths.items()}
