"""Plots a newcomer can read without explanation.

``plot_learning_curve``: return (and episode length) per episode, the mean across seeds with a
10–90 % band across seeds, smoothed by a moving average whose width is written on the axis.
``plot_q_values``: the state values max_a Q(s, a) of a grid world as a heatmap with the greedy
action drawn as an arrow in every cell and walls, holes, cliff, goals and the start marked and
labelled; optionally beside the optimal values from value iteration.

matplotlib runs with the non-interactive Agg backend; each function writes one PNG and returns
its path.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from qlearn.envs.protocol import GRID_ACTIONS, GridLayout

_ARROW_DXY = {0: (0.0, -1.0), 1: (0.0, 1.0), 2: (-1.0, 0.0), 3: (1.0, 0.0)}  # image y grows downwards
_MARKS = {
    "G": ("goal", "#2e7d32"),
    "H": ("hole", "#b71c1c"),
    "C": ("cliff", "#6d4c41"),
}


def _pyplot():
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path: str | os.PathLike) -> Path:
    import io

    path = Path(path)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, bbox_inches="tight")
    _pyplot().close(fig)
    tmp = path.with_name(f".{path.name}.tmp")
    with open(tmp, "wb") as f:
        f.write(buf.getvalue())
    os.replace(tmp, path)
    return path


def moving_average(x: np.ndarray, width: int) -> np.ndarray:
    """Trailing moving average along the last axis, ignoring NaN; the first points average what exists."""
    x = np.asarray(x, dtype=float)
    if width <= 1:
        return x
    valid = ~np.isnan(x)
    filled = np.where(valid, x, 0.0)
    csum = np.cumsum(filled, axis=-1)
    ccount = np.cumsum(valid, axis=-1)
    shifted_sum = np.concatenate([np.zeros(x.shape[:-1] + (width,)), csum[..., :-width]], axis=-1)
    shifted_cnt = np.concatenate([np.zeros(x.shape[:-1] + (width,)), ccount[..., :-width]], axis=-1)
    total = csum - shifted_sum[..., : x.shape[-1]]
    count = ccount - shifted_cnt[..., : x.shape[-1]]
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(count > 0, total / np.maximum(count, 1), np.nan)


def default_smoothing(num_episodes: int) -> int:
    return int(max(1, min(100, num_episodes // 40)))


def plot_learning_curve(
    episode_returns: np.ndarray,
    path: str | os.PathLike,
    *,
    episode_lengths: np.ndarray | None = None,
    title: str = "Learning curve",
    smoothing: int | None = None,
    reference_return: float | None = None,
    reference_label: str = "optimal policy",
) -> Path:
    """Mean return per episode across seeds with a 10–90 % band (smoothed); lengths in a second panel.

    ``episode_returns`` / ``episode_lengths`` are (seeds, episodes), NaN (or -1 for lengths) where a
    seed completed fewer episodes. ``reference_return`` draws a dashed line (e.g. the optimal
    policy's expected return).
    """
    plt = _pyplot()
    returns = np.atleast_2d(np.asarray(episode_returns, dtype=float))
    seeds, episodes = returns.shape
    width = default_smoothing(episodes) if smoothing is None else max(1, int(smoothing))
    panels = [("return per episode", returns, reference_return)]
    if episode_lengths is not None:
        lengths = np.atleast_2d(np.asarray(episode_lengths, dtype=float))
        lengths = np.where(lengths < 0, np.nan, lengths)
        panels.append(("steps per episode", lengths, None))
    fig, axes = plt.subplots(len(panels), 1, figsize=(8, 3.4 * len(panels)), sharex=True, squeeze=False)
    x = np.arange(1, episodes + 1)
    for ax, (label, data, ref) in zip(axes[:, 0], panels):
        smooth = moving_average(data, width)
        with np.errstate(all="ignore"), _quiet_nan_warnings():
            mean = np.nanmean(smooth, axis=0)
            if seeds > 1:
                lo, hi = np.nanpercentile(smooth, [10, 90], axis=0)
        ax.plot(x, mean, color="#1565c0", lw=1.8, label=f"mean over {seeds} seed{'s' * (seeds > 1)}")
        if seeds > 1:
            ax.fill_between(x, lo, hi, color="#1565c0", alpha=0.22, lw=0, label="10–90 % of seeds")
        elif width > 1:
            ax.plot(x, data[0], color="#1565c0", alpha=0.2, lw=0.8, label="raw")
        if ref is not None and np.isfinite(ref):
            ax.axhline(ref, color="#2e7d32", ls="--", lw=1.3, label=f"{reference_label} ({ref:.3g})")
        smooth_note = f" (moving average of {width})" if width > 1 else ""
        ax.set_ylabel(label + smooth_note)
        ax.grid(alpha=0.3)
        ax.legend(loc="best", fontsize=9, framealpha=0.85)
    axes[-1, 0].set_xlabel("episode")
    axes[-1, 0].set_xlim(1, max(episodes, 2))
    axes[0, 0].set_title(title)
    fig.tight_layout()
    return _save(fig, path)


class _quiet_nan_warnings:
    def __enter__(self):
        import warnings

        self._ctx = warnings.catch_warnings()
        self._ctx.__enter__()
        warnings.simplefilter("ignore", RuntimeWarning)

    def __exit__(self, *exc):
        self._ctx.__exit__(*exc)


def plot_q_values(
    layout: GridLayout,
    q: np.ndarray,
    path: str | os.PathLike,
    *,
    title: str = "Learned state values and greedy policy",
    reference_q: np.ndarray | None = None,
    reference_title: str = "Optimal (value iteration)",
) -> Path:
    """Heatmap of max_a Q(s, a) per cell with greedy arrows; beside ``reference_q`` if given."""
    plt = _pyplot()
    panels = [(title, np.asarray(q, dtype=float))]
    if reference_q is not None:
        panels.append((reference_title, np.asarray(reference_q, dtype=float)))
    rows, cols = layout.shape
    decision = _decision_mask(layout)
    values = [_cell_values(layout, qq, decision) for _, qq in panels]
    finite = np.concatenate([v[np.isfinite(v)] for v in values]) if values else np.array([0.0])
    vmin, vmax = (float(finite.min()), float(finite.max())) if finite.size else (0.0, 1.0)
    if vmax - vmin < 1e-9:
        vmin, vmax = vmin - 0.5, vmax + 0.5
    cell = max(0.55, min(1.1, 7.0 / max(rows, cols)))
    fig_w = len(panels) * (cols * cell + 0.6) + 1.4
    fig_h = rows * cell + 1.3
    fig, axes = plt.subplots(1, len(panels), figsize=(fig_w, fig_h), squeeze=False)
    cmap = plt.get_cmap("viridis").copy()
    cmap.set_bad("#cfcfcf")
    fontsize = max(6.0, min(11.0, 44.0 / max(rows, cols)))
    image = None
    for ax, (panel_title, qq), grid_values in zip(axes[0], panels, values):
        image = ax.imshow(grid_values, cmap=cmap, vmin=vmin, vmax=vmax, origin="upper")
        _draw_cells(ax, layout, qq, grid_values, decision, vmin, vmax, fontsize)
        ax.set_title(panel_title, fontsize=11)
        ax.set_xticks(range(cols))
        ax.set_yticks(range(rows))
        ax.set_xlabel("column")
        ax.set_ylabel("row")
        ax.set_xticks(np.arange(-0.5, cols, 1), minor=True)
        ax.set_yticks(np.arange(-0.5, rows, 1), minor=True)
        ax.grid(which="minor", color="white", lw=1.5)
        ax.tick_params(which="minor", length=0)
    cbar = fig.colorbar(image, ax=list(axes[0]), fraction=0.046 * len(panels) / max(1, len(panels)), pad=0.03)
    cbar.set_label("state value  max_a Q(s, a)")
    legend = "arrow = greedy action   S start   " + "   ".join(
        f"{letter} {name}" for letter, (name, _) in _MARKS.items() if np.any(layout.kind == letter)
    )
    if np.any(layout.kind == "#") or np.any(layout.state_of_cell < 0):
        legend += "   grey = wall"
    fig.text(0.01, 0.005, legend, fontsize=9, ha="left", va="bottom", color="#333333")
    return _save(fig, path)


def _decision_mask(layout: GridLayout) -> np.ndarray:
    kind = np.asarray(layout.kind).astype(str)
    return (np.asarray(layout.state_of_cell) >= 0) & ~np.isin(kind, ["#", "G", "H", "C"])


def _cell_values(layout: GridLayout, q: np.ndarray, decision: np.ndarray) -> np.ndarray:
    soc = np.asarray(layout.state_of_cell)
    out = np.full(soc.shape, np.nan)
    v = q.max(axis=1)
    out[decision] = v[soc[decision]]
    return out


def _draw_cells(ax, layout, q, grid_values, decision, vmin, vmax, fontsize) -> None:
    from matplotlib.patches import Rectangle

    soc = np.asarray(layout.state_of_cell)
    kind = np.asarray(layout.kind).astype(str)
    rows, cols = soc.shape
    mid = (vmin + vmax) / 2
    for r in range(rows):
        for c in range(cols):
            k = kind[r, c]
            if soc[r, c] < 0 or k == "#":
                ax.add_patch(Rectangle((c - 0.5, r - 0.5), 1, 1, facecolor="#9e9e9e", hatch="//", edgecolor="#757575", lw=0))
                continue
            if k in _MARKS:
                name, color = _MARKS[k]
                ax.add_patch(Rectangle((c - 0.5, r - 0.5), 1, 1, facecolor=color, edgecolor="white", lw=0))
                reward = float(layout.values[r, c])
                label = f"{k}\n{name}" + (f"\n{reward:+g}" if reward else "")
                ax.text(c, r, label, ha="center", va="center", color="white", fontsize=fontsize * 0.85, weight="bold")
                continue
            state = int(soc[r, c])
            text_color = "black" if grid_values[r, c] > mid else "white"
            best = int(np.argmax(q[state]))
            ties = np.isclose(q[state], q[state, best], rtol=0, atol=1e-9)
            shown = np.flatnonzero(ties) if ties.sum() < len(ties) else [best]
            for a in shown:  # ties are all drawn; a cell where every action ties gets one arrow
                dx, dy = _ARROW_DXY.get(int(a), (0.0, 0.0))
                cy = r - 0.12
                ax.annotate(
                    "",
                    xy=(c + 0.24 * dx, cy + 0.2 * dy),
                    xytext=(c - 0.24 * dx * (len(shown) == 1), cy - 0.2 * dy * (len(shown) == 1)),
                    arrowprops=dict(arrowstyle="-|>", color=text_color, lw=1.5, mutation_scale=8 + fontsize),
                )
            ax.text(c, r + 0.3, f"{grid_values[r, c]:.2f}", ha="center", va="center",
                    color=text_color, fontsize=fontsize * 0.8)
            if k == "S":
                ax.text(c - 0.44, r - 0.44, "S", ha="left", va="top", color=text_color, fontsize=fontsize * 0.8, weight="bold")
            elif k == "-":
                ax.text(c + 0.44, r - 0.44, f"{float(layout.values[r, c]):+g}", ha="right", va="top",
                        color=text_color, fontsize=fontsize * 0.7)


def action_names_for(num_actions: int) -> tuple[str, ...]:
    return GRID_ACTIONS if num_actions == 4 else tuple(str(a) for a in range(num_actions))
