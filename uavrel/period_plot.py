"""``RUN_DIR/report/periods.png``: an online run's periods against mission time (summary.json's
``periods``, uavrel/periods.py).

Three panels share the time axis (``period x motion.period_s``): the error over all UAVs of each
period against that period's centralized solution; the radio packets per UAV of the period's
iterations (and its one Init_cmd each); the virtual time of the period's iterations and of its
initialisation. Kept apart from :mod:`uavrel.report`, which calls :func:`plot_periods` when the
summary has periods.
"""

from __future__ import annotations

from pathlib import Path


def plot_periods(out_dir: Path, periods: list[dict]) -> Path:
    """Write ``periods.png`` into ``out_dir`` and return its path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = [r["time_s"] for r in periods]
    fig, ax = plt.subplots(3, 1, figsize=(9, 9), sharex=True)
    ax[0].plot(t, [r["rmse_all"]["rmse_t_m"] for r in periods], "o-", label="distributed, all UAVs")
    ax[0].plot(t, [r["centralized_rmse_all"]["rmse_t_m"] for r in periods], "s--", label="centralized, all UAVs")
    ax[0].set(ylabel="translation RMSE (m)", title="error per period")
    ax[0].legend()
    ax[1].plot(t, [r["iteration_packets_per_uav_mean"] for r in periods], "o-", label="iteration (StateRefresh_cmd)")
    ax[1].plot(t, [r["init_packets_per_uav_mean"] for r in periods], "s--", label="init (Init_cmd)")
    ax[1].set(ylabel="packets per UAV", title="radio cost per period")
    ax[1].legend()
    ax[2].plot(t, [r["iteration_virtual_time_ms"] for r in periods], "o-", label="iterations")
    ax[2].plot(t, [r["lti_virtual_time_ms"] for r in periods], "s--", label="initialisation (LTI)")
    ax[2].set(xlabel="mission time (s)", ylabel="virtual time (ms)", title="time per period (physical clock)")
    ax[2].legend()
    fig.tight_layout()
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / "periods.png"
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path
