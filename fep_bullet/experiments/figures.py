"""Every figure the commands draw: from a run's saved files (history.csv, config.toml, the json summaries)
or, for a chain's and a repertoire's drawings, from the arrays passed in."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..config import load_config
from ..plots import _pyplot, save_figure
from .common import read_history
from .metrics import chance_index_error


def binned(values: np.ndarray, bins: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Centres, means and 95% half-widths of ``bins`` consecutive bins of a series of shape (E,)."""
    E = values.shape[0]
    edges = np.linspace(0, E, max(1, min(bins, E)) + 1).astype(int)
    parts = [values[a:b] for a, b in zip(edges[:-1], edges[1:]) if b > a]
    centres = [(a + b - 1) / 2 for a, b in zip(edges[:-1], edges[1:]) if b > a]
    half = [1.96 * v.std(ddof=1) / np.sqrt(v.size) if v.size > 1 else 0.0 for v in parts]
    return np.array(centres), np.array([v.mean() for v in parts]), np.array(half)


def plot_training_curves(run: Path, path: Path, bins: int = 100) -> None:
    """Paper's fig. 5 from a run folder's history.csv and config.toml: inaccuracy and complexity (nats)
    against the iteration, binned with 95% bands, the search std and Kohonen width on twin axes."""
    plt = _pyplot()
    cfg = load_config(Path(run) / "config.toml")
    h = read_history(run)
    E, n = h["e"].size, cfg.search.primitives
    # Constrained layout makes room between the panels for the left one's right-hand axis and its label.
    fig, axes = plt.subplots(1, 2, figsize=(11, 3.8), layout="constrained")
    for ax, key, colour in ((axes[0], "inaccuracy", "tab:blue"), (axes[1], "complexity", "tab:red")):
        c, m, w = binned(h[key], bins)
        ax.plot(c, m, color=colour, lw=1.5)
        ax.fill_between(c, m - w, m + w, color=colour, alpha=0.25, lw=0)
        ax.set(xlabel="iteration e", ylabel=f"{key} (nats)")
        ax.grid(alpha=0.3)
        tw = ax.twinx()
        tw.plot(np.arange(E), h["sigma"], color="0.4", lw=0.8, ls="--", label="search std σ")
        tw.plot(np.arange(E), h["sigma_k"] / n, color="0.6", lw=0.8, ls=":", label="Kohonen width / n")
        tw.set_ylabel("schedules")
        tw.legend(loc="upper right", fontsize=7)
    fe = cfg.free_energy
    fig.suptitle(f"Training curves: n = {n}, E = {cfg.search.iterations}, β = {fe.beta:g}, inaccuracy = "
                 f"{fe.inaccuracy}, {cfg.search.pairs} pair(s)", fontsize=10)
    save_figure(fig, path)


def plot_primitives(detail: dict[str, np.ndarray], filters: np.ndarray, size: int, final: dict[str, Any],
                    path: Path) -> None:
    """Paper's fig. 7: each primitive's drawing (blue) over its Kohonen filter k (red)."""
    plt = _pyplot()
    images, winners, paths = detail["images"], detail["winners"], detail["paths"]
    n = images.shape[0]
    cols = min(10, n)
    rows = int(np.ceil(n / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(1.3 * cols, 1.45 * rows + 0.9), squeeze=False)
    # Every panel shows the same square window: the pixels inked by any primitive or held by any
    # filter, with a margin (strokes of 1 s cover a small part of the canvas).
    norm = filters / np.maximum(filters.max(axis=1, keepdims=True), 1e-12)
    used = ((images > 0.5) | (norm > 0.1)).any(axis=0).reshape(size, size)
    rs, cs = np.nonzero(used) if used.any() else (np.array([0, size - 1]), np.array([0, size - 1]))
    half = min(max(rs.max() - rs.min(), cs.max() - cs.min()) / 2 + 3, size / 2)
    r_mid, c_mid = np.clip([(rs.max() + rs.min()) / 2, (cs.max() + cs.min()) / 2], half - 0.5, size - 0.5 - half)
    for k in range(rows * cols):
        ax = axes[k // cols, k % cols]
        ax.set(xticks=[], yticks=[])
        if k >= n:
            ax.axis("off")
            continue
        rgb = _red_filter(filters[k].reshape(size, size), 0.8)
        rgb[images[k].reshape(size, size) > 0.5] = (0.1, 0.2, 0.95)
        ax.imshow(rgb, interpolation="nearest")
        ax.set(xlim=(c_mid - half, c_mid + half), ylim=(r_mid + half, r_mid - half))
        d = paths[k, -1] - paths[k, 0]
        ang = np.degrees(np.arctan2(d[1], d[0]))
        colour = "black" if winners[k] == k else "darkorange"
        ax.set_title(f"primitive {k}: filter {winners[k]}\nstroke {ang:+.0f}°", fontsize=6, color=colour)
    fig.suptitle(f"{final['distinct_winners']}/{n} filters won a primitive, mean index error "
                 f"{final['mean_index_error']:.2f} (chance {chance_index_error(n):.1f})\n"
                 f"Panel k: primitive k's drawing (blue) over Kohonen filter k (red); its title names the filter "
                 f"the drawing matches best (orange when not k).\nShown: {2 * half:.0f} of the canvas's {size} px. "
                 f"Stroke direction against ring position: R = {final['topology_alignment']:.2f} "
                 f"(s = {final['topology_direction']:+d}, permutation p = {final['topology_p_value']:.3g})",
                 fontsize=7)
    save_figure(fig, path)


def _red_filter(f: np.ndarray, strength: float) -> np.ndarray:
    """An RGB image (size, size, 3) of a filter in red on white, its maximum at ``strength``."""
    rgb = np.ones(f.shape + (3,))
    rgb[..., 1:] -= strength * (f / max(f.max(), 1e-12))[..., None]
    return rgb


def plot_chain(classifier, summary: dict[str, Any], paths: list[np.ndarray],
               image: np.ndarray, out: Path) -> None:
    """Paper's fig. 8: the target's filter, the chained drawing, and the posterior."""
    plt = _pyplot()
    letter = summary["letter"]
    c = classifier.canvas
    half = c.extent / 2.0
    ext = (-half, half, -half, half)
    f = classifier.means[classifier.index(letter)].reshape(c.size, c.size)
    fig, axes = plt.subplots(1, 3, figsize=(11.5, 4.0), gridspec_kw={"width_ratios": [1, 1, 0.9]})
    axes[0].imshow(f, cmap="gray_r", vmin=0, vmax=max(f.max(), 1e-12), extent=ext, interpolation="nearest")
    axes[0].set_title(f"filter of '{letter}' (mean train image)", fontsize=9)
    ax = axes[1]
    rgb = _red_filter(f, 0.35)
    rgb[np.asarray(image).reshape(c.size, c.size) > 0.5] = (0.72, 0.72, 0.72)
    ax.imshow(rgb, extent=ext, interpolation="nearest")
    colours = plt.get_cmap("tab10")
    for m, (p, k) in enumerate(zip(paths, summary["ks"])):
        ax.plot(p[:, 0], p[:, 1], color=colours(m % 10), lw=1.8, label=f"{m + 1}: k={k}")
        ax.plot(p[0, 0], p[0, 1], "o", color="black", ms=3.5, zorder=5)
    if paths:
        ax.plot(paths[-1][-1, 0], paths[-1][-1, 1], "o", color="black", ms=3.5, zorder=5)
        ax.plot(0.0, 0.0, "s", color="black", ms=5, zorder=6)
    ax.set(xlim=(-half, half), ylim=(-half, half))
    ax.legend(fontsize=6, loc="lower right", framealpha=0.7)
    ax.set_title(f"{summary['steps']} primitives (pen paths; grey: drawn pixels)", fontsize=9)
    for a in axes[:2]:
        a.set_xlabel("u (m)", fontsize=8)
        a.set_ylabel("v (m)", fontsize=8)
        a.tick_params(labelsize=7)
    ax = axes[2]
    letters = summary["letters"]
    x = np.arange(len(letters))
    ax.bar(x, [summary["q"][a] for a in letters],
           color=["tab:green" if a == letter else "tab:gray" for a in letters])
    ax.plot(x, [summary["preferences"][a] for a in letters], "_", color="black", ms=18, mew=2, label="p(σ)")
    ax.set_xticks(x, letters)
    ax.set(ylim=(0, 1.05), ylabel="q(σ | o)")
    ax.legend(fontsize=7)
    ax.set_title(f"argmax '{summary['argmax']}' ({'hit' if summary['hit'] else 'miss'}), "
                 f"KL(q||p) = {summary['complexity']:.2f} nats", fontsize=9)
    fig.suptitle(f"Chaining towards '{letter}': k = {summary['ks']}, temperature {summary['temperature']:.3g}, "
                 f"ambiguity {summary['ambiguity']}", fontsize=10)
    fig.tight_layout()
    save_figure(fig, out)


def plot_trace(summary: dict[str, Any], template: np.ndarray, paths: list[np.ndarray], image: np.ndarray,
               canvas, out: Path) -> None:
    """A traced letter (``chain --model path``): the template (grey) under the pen path of each action, and
    the drawing as the canvas holds it."""
    plt = _pyplot()
    half = canvas.extent / 2.0
    fig, axes = plt.subplots(1, 2, figsize=(8.5, 4.2))
    ax = axes[0]
    ax.plot(template[:, 0], template[:, 1], color="0.75", lw=5, solid_capstyle="round", label="template")
    colours = plt.get_cmap("tab10")
    for m, (p, k, t) in enumerate(zip(paths, summary["ks"], summary["durations"])):
        ax.plot(p[:, 0], p[:, 1], color=colours(m % 10), lw=1.6, label=f"{m + 1}: k={k}, {t} steps" if m < 12 else None)
    ax.plot(0.0, 0.0, "s", color="black", ms=5, zorder=6)
    pts = np.vstack([template] + list(paths))
    mid, span = (pts.max(axis=0) + pts.min(axis=0)) / 2, max(float(np.ptp(pts, axis=0).max()) / 2 + 0.05, 0.1)
    ax.set(xlim=(mid[0] - span, mid[0] + span), ylim=(mid[1] - span, mid[1] + span), aspect="equal",
           xlabel="u (m)", ylabel="v (m)")
    ax.legend(fontsize=6, loc="best", framealpha=0.7)
    ax.set_title(f"{summary['steps']} actions, {100 * summary['written']:.0f}% of the template written", fontsize=9)
    ax = axes[1]
    ax.imshow(1.0 - np.asarray(image).reshape(canvas.size, canvas.size), cmap="gray", vmin=0, vmax=1,
              extent=(-half, half, -half, half), interpolation="nearest")
    ax.set(xlabel="u (m)", ylabel="v (m)")
    verdict = summary.get("read_as")
    ax.set_title("the drawing" + ("" if "legible" not in summary else
                                   f": read as '{verdict}'" if verdict else ": read as no letter"), fontsize=9)
    fig.suptitle(f"Tracing '{summary['letter']}' by least expected free energy (G = {summary['efe_total']:.1f} nats)",
                 fontsize=10)
    fig.tight_layout()
    save_figure(fig, out)


def plot_sweep(summary: dict[str, Any], path: Path, others: Sequence[dict[str, Any]] = ()) -> None:
    """Mean index error against beta (log x), error bars = standard error over seeds."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(5.5, 3.6))
    for s in (summary, *others):
        entries = sorted(s["betas"].values(), key=lambda e: e["beta"])
        b = [e["beta"] for e in entries]
        m = [e["mean"]["mean_index_error"] for e in entries]
        err = [e["sem"]["mean_index_error"] for e in entries]
        ax.errorbar(b, m, yerr=err, marker="o", capsize=3,
                    label=f"{s['inaccuracy']} (ρ = {s['spearman_rho_beta_le_1']:+.2f} for β ≤ 1)")
    ax.set_xscale("log", base=2)
    ax.set(xlabel="β", ylabel="final mean |i_w − k| (cyclic)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(f"n = {summary['primitives']}, E = {summary['iterations']}, {len(summary['seeds'])} seeds",
                 fontsize=9)
    save_figure(fig, path)


def _interval(entries: list[dict[str, Any]], key: str = "mean") -> tuple[np.ndarray, np.ndarray]:
    """The ``key`` values (k,) of summaries with bootstrap bounds, and their error bars (2, k) for matplotlib."""
    v = np.array([e[key] for e in entries])
    return v, np.array([v - [e["bootstrap95_low"] for e in entries], [e["bootstrap95_high"] for e in entries] - v])


def plot_chaining(report: dict[str, Any], path: Path) -> None:
    """Final complexity (class model) or the share of letters legible (path model), left: learned and random
    means per size; right: their paired difference.  Bars: bootstrap 95% intervals over repertoires."""
    plt = _pyplot()
    path_model = report.get("model") == "path"
    st = report["statistics"]["legible" if path_model else "complexity"]
    sizes = report["sizes"]
    x = np.arange(len(sizes))
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(10, 3.6))
    for off, kind, colour in ((-0.2, "learned", "tab:blue"), (0.2, "random", "tab:gray")):
        m, err = _interval([st["per_size"][str(n)][kind] for n in sizes])
        ax.bar(x + off, m, width=0.38, yerr=err, capsize=3, color=colour, label=kind)
    ax.set_xticks(x, [str(n) for n in sizes])
    ax.set(xlabel="repertoire size n", ylabel="share of letters legible (judge)" if path_model else
           "final complexity KL(q ∥ p) (nats)")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3, axis="y")
    d, err = _interval([st["per_size"][str(n)] for n in sizes] + [st["pooled"]], "mean_difference")
    xs = np.arange(d.size)
    bx.errorbar(xs, d, yerr=err, fmt="o", capsize=3, color="tab:blue")
    bx.axhline(0.0, color="black", lw=0.8)
    bx.set_xticks(xs, [str(n) for n in sizes] + ["pooled"])
    bx.set(xlabel="repertoire size n", ylabel="learned − random (paired)")
    bx.grid(alpha=0.3, axis="y")
    how = "path model" if path_model else f"ambiguity {report['ambiguity']}"
    fig.suptitle(f"{report['repertoires']} repertoires per size × letters {' '.join(report['letters'])}, "
                 f"E = {report['iterations']}, {how}, letters {report['letter_size']:g} m; "
                 f"bars: bootstrap 95% intervals over repertoires", fontsize=8)
    save_figure(fig, path)


def plot_comparison(report: dict[str, Any], path: Path) -> None:
    """One panel per measure (final complexity, hit rate): each method's mean per size, and its paired
    difference with fep pooled over sizes (right of the dashed line).  Bars: bootstrap 95% intervals over
    repertoires."""
    plt = _pyplot()
    methods, sizes = report["methods"], report["sizes"]
    fig, axes = plt.subplots(1, 2, figsize=(11, 3.8))
    w = 0.8 / len(methods)
    for ax, metric, label in zip(axes, ("complexity", "legible"), ("final complexity KL(q ∥ p) (nats)",
                                                                   "share of letters legible (judge)")):
        st = report["statistics"][metric]
        for j, m in enumerate(methods):
            mean, err = _interval([st["per_size"][str(n)][m] for n in sizes])
            ax.bar(np.arange(len(sizes)) + (j - (len(methods) - 1) / 2) * w, mean, width=w, yerr=err, capsize=2,
                   label=m)
        for j, m in enumerate(methods[1:]):
            d, err = _interval([st["pooled_minus_fep"][m]], "mean_difference")
            ax.errorbar([len(sizes) + 0.5 + j * w], d, yerr=err, fmt="o", capsize=3, color=f"C{j + 1}")
        ax.axvline(len(sizes) - 0.1, color="gray", ls="--", lw=0.8)
        ax.axhline(0.0, color="black", lw=0.8)
        ax.set_xticks(list(range(len(sizes))) + [len(sizes) + 0.5], [str(n) for n in sizes] + ["− fep, pooled"])
        ax.set(xlabel="repertoire size n", ylabel=label)
        ax.grid(alpha=0.3, axis="y")
    axes[0].legend(fontsize=7)
    fig.suptitle(f"{report['repertoires']} repertoires per method and size (the same reservoirs) × letters "
                 f"{' '.join(report['letters'])}, E = {report['iterations']}, planner {report['planner']}; "
                 f"bars: bootstrap 95% intervals over repertoires", fontsize=8)
    save_figure(fig, path)


def plot_drawings(report: dict[str, Any], references: dict[str, np.ndarray], s: int, path: Path,
                  crop: int = 8) -> None:
    """The chains' final canvases (black) over their letter's faint reference (the class model's filter or the
    path model's template), letters (rows) x sizes x kinds x repertoires: titled with what the judge reads,
    framed green where it reads the drawing's letter; ``s`` the canvas side (px), ``crop`` px cut off."""
    plt = _pyplot()
    letters, sizes, R = report["letters"], report["sizes"], report["repertoires"]
    by = {(c["size"], c["repertoire"], c["kind"], c["letter"]): c for c in report["chains"]}
    cols = [(n, kind, r) for n in sizes for kind in report.get("methods", ("learned", "random")) for r in range(R)]
    fig, axes = plt.subplots(len(letters), len(cols) + 1, figsize=(0.95 * (len(cols) + 1), 1.05 * len(letters)),
                             squeeze=False)
    view = slice(crop, s - crop)
    for i, L in enumerate(letters):
        f = np.asarray(references[L], dtype=float).reshape(s, s)
        f = f / max(f.max(), 1e-12)
        axes[i, 0].imshow(f[view, view], cmap="gray_r", vmin=0, vmax=1, interpolation="nearest")
        axes[i, 0].set_ylabel(f"'{L}'", rotation=0, labelpad=12, fontsize=10)
        for j, (n, kind, r) in enumerate(cols, start=1):
            rec = by[(n, r, kind, L)]
            rgb = np.ones((s, s, 3)) - 0.25 * f[..., None]
            rgb.reshape(s * s, 3)[rec["ink"]] = 0.0  # the inked pixels (flat indices) in black
            ax = axes[i, j]
            ax.imshow(rgb[view, view], interpolation="nearest")
            ax.set_title(rec["read_as"] or "-", fontsize=7, pad=2)
            if rec["legible"]:
                for sp in ax.spines.values():
                    sp.set_edgecolor("tab:green")
                    sp.set_linewidth(2.5)
            if i == 0:
                ax.text(0.5, 1.35, f"n={n} {kind[:5]} r{r}", transform=ax.transAxes, ha="center", fontsize=6)
    axes[0, 0].set_title("filter" if report.get("model", "classes") == "classes" else "template", fontsize=7, pad=2)
    for ax in axes.flat:
        ax.set(xticks=[], yticks=[])
    how = (f"M = {report['steps']}, classes {report.get('classes', 'paper')}" if report.get("model") != "path"
           else "path model")
    fig.suptitle(f"Chained drawings ({how}); title: what the judge reads; green frame: legible as its letter",
                 fontsize=8)
    fig.tight_layout(rect=(0, 0, 1, 0.96))
    save_figure(fig, path)


def plot_late_climb(r: dict[str, Any], path: Path) -> None:
    """Inaccuracy binned over training, mean and range over seeds per learning variant (``report.json``)."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7, 3.6))
    for variant, colour in (("unit_step", "tab:blue"), ("paper_order", "tab:green"), ("probe_step", "tab:red")):
        runs = r["learning"][variant]
        x = np.array(runs[0]["history"]["bin_starts"])
        y = np.array([run["history"]["binned_inaccuracy"] for run in runs])
        ax.plot(x, y.mean(axis=0), color=colour, label=f"{variant} (mean of {len(runs)} seeds)")
        ax.fill_between(x, y.min(axis=0), y.max(axis=0), color=colour, alpha=0.15, lw=0)
    floor = r["learning"]["unit_step"][0]["history"]["sigma_floor_from"]
    ax.axvline(floor, color="0.4", ls="--", lw=0.8, label="search std at its floor")
    ax.set(xlabel="iteration e", ylabel="inaccuracy (nats, binned)", yscale="log")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    save_figure(fig, path)
