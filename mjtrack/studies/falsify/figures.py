"""A falsification's two figures: each trial's best robustness against simulations, and the worst witness."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ...verdict.theorem1 import envelope_of


def draw(out: Path, f, trials, result, summary) -> list[Path]:
    """figures/robustness.png and figures/witness_error.png (the worst witness's ||e(t)|| and its envelope)."""
    from ...outputs import files
    from ...outputs.figures import subplots

    fig, ax = subplots(figsize=(7, 4.2))
    for t in trials:
        curve = np.array(t.curve, dtype=float)
        n = np.arange(1, len(curve) + 1)
        ax.step(n, np.where(np.isfinite(curve), curve, np.nan), where="post", lw=1.0,
                color="tab:red" if t.first is not None else "tab:blue", alpha=0.8)
        if t.first is not None:
            ax.plot(t.first, curve[t.first - 1], "x", color="tab:red")
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set_xlabel("simulations")
    ax.set_ylabel(f"best robustness of {f.objective}")
    ax.set_title(f"{f.camp.name}: {f.optimizer}, {sum(t.first is not None for t in trials)} of {len(trials)} "
                 "trials falsified (red)")
    fig.tight_layout()
    paths = [files.savefig(fig, out, "figures/robustness.png", dpi=110)]

    fig, ax = subplots(figsize=(7, 4.2))
    t = result.column("t")
    ax.semilogy(t, np.maximum(result.position_error(), 1e-12), color="tab:blue", label="||p - p_d||")
    env = envelope_of(summary["theorem1"], t)
    if np.isfinite(env).any():
        ax.semilogy(t, env, "k--", lw=1.0, label="Theorem 1's envelope")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("m")
    ax.set_title(f"{f.camp.name}: the worst witness ({summary['status']})")
    ax.legend()
    fig.tight_layout()
    return [*paths, files.savefig(fig, out, "figures/witness_error.png", dpi=110)]
