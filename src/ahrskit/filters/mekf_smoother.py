r"""``mekf-smoother``: the forward ``mekf`` plus a Rauch–Tung–Striebel pass on the error state.

For a recording, every sample can use the future too. The forward pass is exactly
:func:`ahrskit.filters.mekf.step` (``MekfParams``; with the ``mekf`` preset it reproduces
``mekf`` to the last bit, rest, disturbance and rejection decisions included); it
stores, per sample, the prior (after propagation) and the posterior nominal state and
covariance, and the transition :math:`F_k`. The backward pass runs the
RTS recursion on the 8-dimensional error state (attitude in the earth frame, gyro bias,
horizontal pseudo-velocity), from the last sample to the first:

.. math::
    δ_{k+1} &= x^s_{k+1} \ominus x^-_{k+1}
        \quad (\text{attitude: } \mathrm{rotvec}(q^s_{k+1} \otimes q^{-*}_{k+1}))\\
    C_k &= P^+_k F_{k+1}^\top (P^-_{k+1})^{-1}\\
    x^s_k &= x^+_k \oplus C_k δ_{k+1}\\
    P^s_k &= P^+_k + C_k (P^s_{k+1} - P^-_{k+1}) C_k^\top

(:math:`C_k` from an :math:`LDL^\top` factorisation of :math:`P^-_{k+1}`, 8×8, no inverse
formed).
The gyro bias is smoothed with the attitude, so a bias learned late (at a final rest)
corrects the beginning; an external acceleration or a magnetic disturbance is bridged
from both sides by the gyro. Memory: about 0.6 kB per sample (the posterior covariances as packed
upper triangles, priors and posteriors of the nominal state, the outputs; the backward pass
recomputes each prior covariance from the posterior, bit for bit as the forward pass did).

Why RTS and not a second, reversed-time filter: the RTS pass reuses the forward
covariances exactly and needs no reversed rest/disturbance logic; the result is the
same as the covariance-weighted fusion of a forward and a backward filter for the
linearised model.

``mekf-smoother-6d`` does the same without magnetometer: inclination is smoothed; heading
is the gyro's and drifts (the smoother cannot observe it either).

Diagnostics: as ``mekf`` (see :mod:`ahrskit.filters.mekf`), with ``gyr_bias``,
``sigma_att`` and ``velocity`` smoothed; ``rest``, ``acc_rejected``, ``mag_disturbed``,
``innov_mag`` and ``mag_ref`` are the forward pass's decisions and values.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ahrskit.filters import mekf
from ahrskit.filters.base import NO_MAG, MethodSpec, register
from ahrskit.filters.mekf import DIAG_SIZE, MekfParams
from ahrskit.filters.mekf.layout import NP, NS
from ahrskit.filters.mekf.smoother_kernels import forward, smooth

__all__ = [
    "DEFAULT",
    "PRESETS",
    "PRESETS_6D",
    "batch",
    "forward",
    "smooth",
]

#: ``mekf``'s parameters but for ``mag_dist_time_s`` (×4: the smoother bridges a disturbed
#: field from both sides, so it can afford to down-weight it more); chosen on the 12 BROAD
#: trials (mean total 1.25°, vqf offline 1.59°; 1.28° with mekf's 0.04, 1.26° with 0.08);
#: leave-one-group-out picks between ×1 and ×8 of 0.04, the middle ×4 is kept.
#:   ahrskit tune ../shared/data/broad --method mekf-smoother --param mag_dist_time_s=0.02:0.5:log
DEFAULT = dataclasses.replace(mekf.DEFAULT, mag_dist_time_s=0.16)
PRESETS = {"default": DEFAULT, "mekf": mekf.DEFAULT}
#: The 6-D smoother shares ``mekf-6d``'s preset (inclination 0.545°, vqf offline 6-D 0.549°).
PRESETS_6D = mekf.PRESETS_6D



def batch(gyr, acc, mag, dt, params: MekfParams):
    """Run ``mekf-smoother`` over a recording (inputs validated by the API)."""
    n = gyr.shape[0]
    has_mag = mag is not None
    xp = np.empty((n, NS))
    xf = np.empty((n, NS))
    pf = np.empty((n, NP))
    d_out = np.empty((n, DIAG_SIZE))
    q_out = np.empty((n, 4))
    c = mekf.coefficients(params)
    forward(mekf.initial_state(), c, gyr, acc, mag if has_mag else NO_MAG, has_mag,
            dt, xp, xf, pf, q_out, d_out)
    smooth(c, acc, dt, xp, xf, pf, q_out, d_out)
    return q_out, mekf.split_diagnostics(d_out)


SUMMARY = "mekf forward + Rauch–Tung–Striebel backward pass (offline)"
register(MethodSpec(
    name="mekf-smoother", summary=SUMMARY, params_type=MekfParams, presets=PRESETS,
    batch=batch, stream=None, uses_mag=True, offline=True, diagnostics=mekf.DIAGNOSTICS.names(),
))
register(MethodSpec(
    name="mekf-smoother-6d", summary=SUMMARY + "; no magnetometer (heading drifts)",
    params_type=MekfParams, presets=PRESETS_6D, batch=batch, stream=None, uses_mag=False,
    offline=True, diagnostics=mekf.DIAGNOSTICS.names(),
))
