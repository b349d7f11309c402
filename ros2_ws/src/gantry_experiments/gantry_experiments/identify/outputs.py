"""
What gantry-identify writes: frf.npz, frf.csv, bode.png, and the summary it prints.

frf.csv has one row per excited line and, per axis a (x1, x2, y), the diagonal responses
``ps_<a>`` (m/A), ``s_<a>`` and ``p_<a>`` (m/A, from the 3 x 3 ``P = PS S^-1``) as real
and imaginary parts, and the coherences ``coh_ps_<a>``, ``coh_s_<a>``. frf.npz holds the
whole 3 x 3 responses (:func:`ilc_core.identify.save_frf`).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from gantry_common.interface import AXES
from ilc_core.identify import FrequencyResponse, save_frf
from ilc_core.model_fit import AxisFit

FRF_NPZ = 'frf.npz'
FRF_CSV = 'frf.csv'
BODE_PNG = 'bode.png'
CARRIAGES = ('X1', 'X2', 'Y')


def csv_header() -> list[str]:
    """Return the columns of frf.csv."""
    names = ['freq_hz']
    for a in AXES:
        for what in ('ps', 's', 'p'):
            names += [f'{what}_{a}_re', f'{what}_{a}_im']
        names += [f'coh_ps_{a}', f'coh_s_{a}']
    return names


def csv_table(frf: FrequencyResponse) -> np.ndarray:
    """Return the rows of frf.csv (F, columns)."""
    ps, s, p = frf.axis_ps(), frf.axis_s(), frf.axis_plant()
    coh_ps = np.diagonal(frf.coherence_ps, axis1=1, axis2=2)
    coh_s = np.diagonal(frf.coherence_s, axis1=1, axis2=2)
    columns = [frf.freqs_hz]
    for j in range(len(AXES)):
        for h in (ps, s, p):
            columns += [h[:, j].real, h[:, j].imag]
        columns += [coh_ps[:, j], coh_s[:, j]]
    return np.column_stack(columns)


def write_frf(out: Path, frf: FrequencyResponse) -> None:
    """Write frf.npz and frf.csv into ``out``."""
    save_frf(frf, out / FRF_NPZ)
    np.savetxt(out / FRF_CSV, csv_table(frf), delimiter=',', header=','.join(csv_header()),
               comments='', fmt='%.9g')


def decibels(h: np.ndarray) -> np.ndarray:
    """Return 20 log10 |h|."""
    return 20.0 * np.log10(np.abs(h))


def write_bode(out: Path, frf: FrequencyResponse) -> None:
    """Write bode.png: per axis, the magnitude and phase of PS, S and P, and the coherence."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    f = frf.freqs_hz
    curves = (('PS (m/A)', frf.axis_ps()), ('S', frf.axis_s()), ('P (m/A)', frf.axis_plant()))
    fig, axes = plt.subplots(3, len(AXES), figsize=(15.0, 9.0), sharex=True, squeeze=False)
    for j, name in enumerate(CARRIAGES):
        for label, h in curves:
            axes[0][j].semilogx(f, decibels(h[:, j]), label=label)
            axes[1][j].semilogx(f, np.degrees(np.unwrap(np.angle(h[:, j]))), label=label)
        axes[2][j].semilogx(f, np.diagonal(frf.coherence_ps, axis1=1, axis2=2)[:, j],
                            label='d -> y')
        axes[2][j].semilogx(f, np.diagonal(frf.coherence_s, axis1=1, axis2=2)[:, j],
                            label='d -> u')
        axes[0][j].set_title(f'{name} excited')
        axes[0][j].set_ylabel('magnitude (dB)')
        axes[1][j].set_ylabel('phase (deg)')
        axes[2][j].set_ylabel('coherence')
        axes[2][j].set_ylim(0.0, 1.05)
        axes[2][j].set_xlabel('frequency (Hz)')
        for row in axes:
            row[j].grid(True, which='both', alpha=0.3)
    axes[0][0].legend(fontsize=8)
    axes[2][0].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / BODE_PNG, dpi=100)
    plt.close(fig)


def summary_lines(frf: FrequencyResponse, bands: list[tuple[float, float]]) -> list[str]:
    """Return the printed summary: per axis, coherence, peak of |S| and of |PS|."""
    lines = [f'{frf.freqs_hz.size} lines from {frf.freqs_hz[0]:g} to {frf.freqs_hz[-1]:g} Hz']
    ps, s, coherence = frf.axis_ps(), frf.axis_s(), frf.axis_coherence()
    for j, name in enumerate(CARRIAGES):
        low, high = bands[j]
        band = ('none' if math.isnan(low) else f'{low:g}-{high:g} Hz')
        peak_s = int(np.argmax(np.abs(s[:, j])))
        peak_ps = int(np.argmax(np.abs(ps[:, j])))
        lines.append(
            f'{name}: coherence > 0.99 on {int(np.sum(coherence[:, j] > 0.99))}/'
            f'{frf.freqs_hz.size} lines ({band}); max |S| {decibels(s[peak_s, j]):.1f} dB '
            f'at {frf.freqs_hz[peak_s]:g} Hz; max |PS| {abs(ps[peak_ps, j]):.3g} m/A at '
            f'{frf.freqs_hz[peak_ps]:g} Hz')
    return lines


def model_lines(deviations: list[tuple[float, float, float, float]]) -> list[str]:
    """Return the printed comparison with the analytic loop, one line per axis."""
    return [f'{name} against the model at rest: PS within {ps_db:.3g} dB, {ps_deg:.3g} deg; '
            f'P within {p_db:.3g} dB, {p_deg:.3g} deg (lines with coherence > 0.99)'
            for name, (ps_db, ps_deg, p_db, p_deg) in zip(CARRIAGES, deviations)]


def fit_lines(fits: list[AxisFit]) -> list[str]:
    """Return the printed fit of each axis: its delay, current loop, mode and residual."""
    def mode(fit: AxisFit) -> str:
        if not fit.mode[0]:
            return 'no mode'
        f, zeta, mu = fit.mode
        return f'a mode at {f:.4g} Hz (damping ratio {zeta:.3g}, mass fraction {mu:.3g})'
    return [f'{name} fitted: {fit.delay} samples of delay, '
            + (f'a {fit.amplifier_bandwidth:.4g} Hz current loop, ' if fit.amplifier_bandwidth
               else 'no current loop, ')
            + f'{mode(fit)}; gain {fit.gain:.3g}, damping {fit.damping:.4g} N s/m; RMS log '
            f'residual {fit.residual:.3g} over {fit.lines} lines'
            for name, fit in zip(CARRIAGES, fits)]
