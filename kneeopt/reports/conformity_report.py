"""Conformity of TKR designs against flexion (the dissertation's Fig. 4.2): CSV and figure."""

from __future__ import annotations

import numpy as np

from kneeopt.io.tables import replace_directory_atomic, write_text_atomic

#: The dissertation's evaluation angles (deg).
CONFORMITY_FLEXION_DEG = (0.0, 30.0, 60.0, 90.0)


def write_conformity_report(out, designs: dict, overwrite=False):
    """``conformity.csv`` (design, kind, condyle, conformity at 0/30/60/90° and every 5°) and
    ``fig_conformity.png`` into directory ``out``; returns {name: conformity at 0/30/60/90}."""
    fine = np.arange(0.0, 120.01, 5.0)
    table = {}
    rows = ["design,kind,condyle," + ",".join(f"conformity_{a:.0f}deg" for a in fine)]
    for (name, kind), d in sorted(designs.items()):
        for side in ("medial", "lateral"):
            c = d.conformity(fine, side)
            rows.append(f"{name},{kind},{side}," + ",".join(f"{v:.4f}" for v in c))
        table[name] = d.conformity(CONFORMITY_FLEXION_DEG).round(3).tolist()

    def write(tmp):
        text = "\n".join(rows) + "\n"
        write_text_atomic(tmp / "conformity.csv", text)
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(6, 4), constrained_layout=True)
        plot_conformity(ax, designs)
        fig.savefig(tmp / "fig_conformity.png", dpi=120)
        plt.close(fig)

    replace_directory_atomic(out, write, overwrite)
    return table


def plot_conformity(ax, designs: dict):
    """Fig. 4.2 on ``ax``: each design's conformity at 0/30/60/90° (medial condyle)."""
    for (name, kind), d in sorted(designs.items()):
        if kind == "CR":
            ax.plot(CONFORMITY_FLEXION_DEG, d.conformity(CONFORMITY_FLEXION_DEG), "o-",
                    label=name)
    ax.set_xlabel("knee flexion (deg)")
    ax.set_ylabel("conformity ratio (femoral / insert sagittal radius)")
    ax.set_ylim(0, 1)
    ax.set_title("Conformity at the dwell point (medial condyle)", fontsize=9)
    ax.legend(fontsize=7)
