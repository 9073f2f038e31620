"""One plot per case: the forces, lengths and the platform's excursion around the fault."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from stewart_hil.paths import (
    require,
    use_mpl_config_dir,
)

from .case import Result


def _plot(
    r: Result,
    out: Path,
    t_ns: np.ndarray,
    legs: np.ndarray,
    force: np.ndarray,
    sync_ns: np.ndarray,
    cyc: np.ndarray,
) -> None:
    use_mpl_config_dir()
    matplotlib = require("matplotlib", "plots")

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if not len(t_ns):
        return
    t0 = sync_ns[cyc == r.first_cycle][0] if r.first_cycle in set(cyc.tolist()) else t_ns[0]
    t = (t_ns - t0) * 1e-9
    win = (t > -0.5) & (t < 1.5)
    fig, (a1, a2) = plt.subplots(2, 1, sharex=True, figsize=(8, 5.5))
    k0 = int(np.searchsorted(t_ns, t0))
    ref = legs[min(k0, len(legs) - 1)]
    for i in range(6):
        a1.plot(t[win], (legs[win, i] - ref[i]) * 1e6, label=f"leg {i + 1}")
        a2.plot(t[win], force[win, i])
    for a in (a1, a2):
        a.axvline(0, color="k", ls="--", lw=0.8)
        if r.latched_cycle is not None and r.latched_cycle in set(cyc.tolist()):
            a.axvline((sync_ns[cyc == r.latched_cycle][0] - t0) * 1e-9, color="r", lw=0.8)
    a1.set_ylabel("leg length - at injection [µm]")
    a2.set_ylabel("force applied [N]")
    a2.set_xlabel("time from the first affected cycle [s] (dashed: injection, red: reaction)")
    a1.legend(ncol=6, fontsize=7)
    a1.set_title(f"case {r.case.number}: {r.case.name} (plant truth)")
    fig.tight_layout()
    fig.savefig(out / f"case-{r.case.number}.png", dpi=90)
    plt.close(fig)
