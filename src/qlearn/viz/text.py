"""Grid worlds and policies drawn as plain text for the terminal.

``render_policy`` draws the greedy action of every cell as an arrow (walls ``#``, goals ``G``,
holes ``H``, cliff ``C``); ``render_values`` writes a number per cell; ``render_q_table`` lists
Q(s, a) per state. For MDPs without a grid, ``render_policy_table`` lists the action per state.
Everything returns a string, so the CLI decides where it goes (stdout, or nowhere with --json).
"""

from __future__ import annotations

import numpy as np

from qlearn.envs.protocol import GRID_ACTIONS, GRID_ARROWS, GridLayout

# Cells where the agent never chooses an action: drawn as their letter, not as an arrow.
_NO_DECISION = {"#": "#", "G": "G", "H": "H", "C": "C"}


def _cell_text(layout: GridLayout, r: int, c: int, policy: np.ndarray, arrows) -> str:
    kind = str(layout.kind[r, c])
    if kind in _NO_DECISION:
        return _NO_DECISION[kind]
    state = int(layout.state_of_cell[r, c])
    if state < 0:
        return "#"
    action = int(policy[state])
    return arrows[action] if 0 <= action < len(arrows) else str(action)


def render_policy(
    layout: GridLayout, policy: np.ndarray, *, title: str | None = None, arrows: tuple[str, ...] | None = None
) -> str:
    """The policy (one action per state) as arrows on the grid, with a legend line.

    The start cell's arrow is bracketed, ``[→]``; a penalty cell's is in parentheses, ``(→)``. ``arrows`` names each action (default: the four
    grid arrows; king-move worlds pass eight).
    """
    policy = np.asarray(policy)
    arrows = tuple(arrows) if arrows else GRID_ARROWS
    rows, cols = layout.shape
    lines = [title] if title else []
    for r in range(rows):
        cells = []
        for c in range(cols):
            text = _cell_text(layout, r, c, policy, arrows)
            kind = layout.kind[r, c]
            cells.append(f"[{text}]" if kind == "S" else f"({text})" if kind == "-" else f" {text} ")
        lines.append("".join(cells).rstrip())
    legend = _legend(layout)
    if legend:
        lines.append(legend)
    return "\n".join(lines)


def _legend(layout: GridLayout) -> str:
    kinds = set(np.asarray(layout.kind).ravel().tolist())
    parts = []
    if "S" in kinds:
        parts.append("[ ] start")
    for letter, meaning in (("G", "goal"), ("H", "hole"), ("C", "cliff"), ("#", "wall")):
        if letter in kinds:
            parts.append(f"{letter} {meaning}")
    if "-" in kinds:
        penalties = sorted({float(v) for v, k in zip(np.ravel(layout.values), np.ravel(layout.kind)) if k == "-"})
        parts.append("( ) penalty " + "/".join(f"{v:g}" for v in penalties))
    return "  ".join(parts)


def render_values(
    layout: GridLayout, values: np.ndarray, *, title: str | None = None, digits: int = 2
) -> str:
    """One number per cell (e.g. V* or max_a Q); walls are ``#``, terminal cells show their letter."""
    values = np.asarray(values, dtype=float)
    rows, cols = layout.shape
    texts = [[_value_text(layout, r, c, values, digits) for c in range(cols)] for r in range(rows)]
    width = max(len(t) for row in texts for t in row)
    lines = [title] if title else []
    for row in texts:
        lines.append(" ".join(t.rjust(width) for t in row).rstrip())
    return "\n".join(lines)


def _value_text(layout: GridLayout, r: int, c: int, values: np.ndarray, digits: int) -> str:
    state = int(layout.state_of_cell[r, c])
    kind = str(layout.kind[r, c])
    if state < 0 or kind == "#":
        return "#"
    if kind in ("G", "H", "C"):
        return kind
    return f"{values[state]:.{digits}f}"


def render_q_table(
    q: np.ndarray,
    *,
    layout: GridLayout | None = None,
    action_names: tuple[str, ...] | None = None,
    title: str | None = None,
    digits: int = 3,
) -> str:
    """Q(s, a) as a table, one row per state (grid states named by ``(row, col)``), best action marked ``*``."""
    q = np.asarray(q, dtype=float)
    num_states, num_actions = q.shape
    if action_names is None:
        action_names = GRID_ACTIONS if layout is not None and num_actions == 4 else tuple(
            f"a{a}" for a in range(num_actions)
        )
    names = _state_names(num_states, layout)
    skip = _non_decision_states(num_states, layout)
    name_w = max(len("state"), *(len(n) for n in names))
    widest = max(len(f"{x:.{digits}f}") for x in q[np.isfinite(q)]) if np.isfinite(q).any() else 4
    cell_w = max(widest + 1, *(len(a) for a in action_names)) + 2
    lines = [title] if title else []
    lines.append("state".ljust(name_w) + "".join(a.rjust(cell_w) for a in action_names))
    for s in range(num_states):
        if s in skip:
            continue
        best = int(np.argmax(q[s]))
        cells = []
        for a in range(num_actions):
            mark = "*" if a == best else " "
            cells.append((f"{q[s, a]:.{digits}f}" + mark).rjust(cell_w))
        lines.append(names[s].ljust(name_w) + "".join(cells))
    return "\n".join(lines)


def render_policy_table(policy: np.ndarray, *, action_names: tuple[str, ...] | None = None,
                        state_names: tuple[str, ...] | None = None) -> str:
    """For MDPs without a grid: ``state -> action`` in a few columns (states by ``state_names``
    where the env names them, e.g. an inventory level)."""
    policy = np.asarray(policy)
    items = []
    for s, a in enumerate(policy.tolist()):
        name = action_names[a] if action_names and 0 <= a < len(action_names) else str(a)
        label = state_names[s] if state_names and s < len(state_names) else str(s)
        items.append(f"{label:>3}: {name}")
    per_line = 8
    return "\n".join("  ".join(items[i : i + per_line]) for i in range(0, len(items), per_line))


def _state_names(num_states: int, layout: GridLayout | None) -> list[str]:
    names = [str(s) for s in range(num_states)]
    if layout is not None:
        for (r, c), s in np.ndenumerate(layout.state_of_cell):
            if 0 <= s < num_states:
                names[int(s)] = f"({r},{c})"
    return names


def _non_decision_states(num_states: int, layout: GridLayout | None) -> set[int]:
    """States not worth a row: terminal cells and walls (walls are states that are never entered)."""
    if layout is None:
        return set()
    on_grid = set()
    out = set()
    for (r, c), s in np.ndenumerate(layout.state_of_cell):
        if 0 <= s < num_states:
            on_grid.add(int(s))
            if str(layout.kind[r, c]) in ("#", "G", "H", "C"):
                out.add(int(s))
    return out | (set(range(num_states)) - on_grid)


def render_baselines(baselines: dict[str, float], optimal: float, *, learned: dict[str, float] | None = None,
                     title: str = "") -> str:
    """Policies' exact values beside the optimum: one row each, with the gap to the optimum as
    a share of its size."""
    rows = [(name, value) for name, value in baselines.items()] + list((learned or {}).items())
    rows.append(("optimal (value iteration)", optimal))
    width = max(len(name) for name, _ in rows)
    lines = [title] if title else []
    for name, value in rows:
        gap = (optimal - value) / max(abs(optimal), 1e-12)
        lines.append(f"  {name:<{width}}  {value:12.4f}" + ("" if name.startswith("optimal") else f"   {100 * gap:6.2f} % below the optimum"))
    return "\n".join(lines)
