"""The picture ``ltc-fit --report`` writes: where the fit is good, and what its lobes look like."""

from __future__ import annotations

import os

import numpy as np

from svbrdf_base.fileio import atomic_write

from . import validation
from .tables import LTCTable

# Cells drawn as lobes: (roughness, view angle in degrees).
REPORT_LOBES = ((0.2, 30.0), (0.2, 70.0), (0.5, 45.0), (0.8, 75.0))
LOBE_PIXELS = 128
# The heat map's colour scale ends here so the well-fitted cells keep their contrast; cells above it
# are drawn in ERROR_OVER_COLOUR and counted in the colour bar's label.
ERROR_COLOUR_CAP = 0.5
ERROR_OVER_COLOUR = "cyan"


def error_scale(fit_error: np.ndarray) -> tuple[float, str]:
    """The heat map's colour range top, and the note that says where it is capped ("" if not)."""
    top = float(np.max(fit_error))
    if top <= ERROR_COLOUR_CAP:
        return top, ""
    over = int(np.count_nonzero(fit_error > ERROR_COLOUR_CAP))
    return ERROR_COLOUR_CAP, (f"colours capped at {ERROR_COLOUR_CAP:g}: {over} cells above "
                              f"(up to {top:.2f}) in {ERROR_OVER_COLOUR}")


def _hemisphere(pixels: int) -> tuple[np.ndarray, np.ndarray]:
    """Unit directions on an orthographic view of the upper hemisphere from above, and a mask."""
    x, y = np.meshgrid(np.linspace(-1, 1, pixels), np.linspace(1, -1, pixels))
    inside = x * x + y * y < 1
    z = np.sqrt(np.clip(1 - x * x - y * y, 0, 1))
    return np.stack([x, y, z], -1), inside


def write_fit_report(path: str | os.PathLike, table: LTCTable, title: str = "") -> None:
    """Heat map of the per-cell fit error and BRDF | LTC lobes for a few cells, as one PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    w, inside = _hemisphere(LOBE_PIXELS)
    fig = plt.figure(figsize=(12, 6.5))
    grid = fig.add_gridspec(2, 1 + len(REPORT_LOBES), width_ratios=[2.2] + [1] * len(REPORT_LOBES))
    ax = fig.add_subplot(grid[:, 0])
    top, capped = error_scale(table.fit_error)
    cmap = matplotlib.colormaps["magma"].with_extremes(over=ERROR_OVER_COLOUR)
    image = ax.imshow(table.fit_error, origin="lower", extent=(0, 1, 0, 1), cmap=cmap, vmin=0, vmax=top,
                      aspect="auto")
    ax.set_xlabel("sqrt(1 - cos theta_v)")
    ax.set_ylabel("roughness r")
    ax.set_title("relative L1 distance lobe vs LTC" + (f"\n{capped}" if capped else ""), fontsize=10)
    fig.colorbar(image, ax=ax, fraction=0.05, extend="max" if capped else "neither")
    for k, (r, deg) in enumerate(REPORT_LOBES):
        cos_t = np.cos(np.radians(deg))
        v = np.array([np.sin(np.radians(deg)), 0, cos_t])
        m_inv, norm, _ = table.lookup(r, cos_t)
        brdf = validation.ggx_spec_cos(v, w, max(r * r, validation.ALPHA_MIN), table.masking)
        ltc = float(norm) * validation.ltc_density(m_inv, w)
        top = np.percentile(brdf[inside], 99.5)
        for row, (name, lobe) in enumerate((("BRDF", brdf), ("LTC", ltc))):
            a = fig.add_subplot(grid[row, 1 + k])
            a.imshow(np.where(inside, lobe, np.nan), cmap="viridis", vmin=0, vmax=top)
            a.set_title(f"{name} r={r} {deg:.0f} deg", fontsize=9)
            a.axis("off")
    fig.suptitle(title or "LTC fit", fontsize=10)
    fig.tight_layout()
    try:
        with atomic_write(path) as tmp:
            fig.savefig(tmp, dpi=90, format="png")
    finally:
        plt.close(fig)
