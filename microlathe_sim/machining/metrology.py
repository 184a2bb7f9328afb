"""Surface metrology of a machined surface by the standards: profile and roundness parameters.

Pure numerics (may import ``microlathe_sim.machining.surface``, ``errors``, numpy and scipy).

Profile (ISO 21920-2/-3, ISO 4287/4288 before them; filters ISO 16610-21, ISO 3274):

- the *primary profile* of a generatrix is the radius minus the programmed (nominal) radius
  along the axis; its *form* is removed by a least-squares line;
- the lambda-s filter (Gaussian low-pass, cut-off ``lambda_s``) removes what a 2 um stylus
  would not see; the lambda-c filter (Gaussian, cut-off ``lambda_c``) separates the waviness
  (its mean line) from the roughness (the rest). The Gaussian weighting function is
  s(x) = exp(-pi (x / (alpha lambda_c))^2) / (alpha lambda_c), alpha = sqrt(ln 2 / pi), so a
  sine of wavelength L keeps exp(-pi (alpha lambda_c / L)^2) of its amplitude in the mean line
  (50 % at L = lambda_c);
- half a cut-off is left out at each end of the traverse (the filter's end effects); what
  remains is the evaluation length, ideally five sampling lengths of lambda_c. When the cut is
  shorter, what there is is used and the result says so (``standard_length`` false, and
  ``sampling_lengths`` the whole ones evaluated; a traverse of at most 1.5 cut-offs is
  evaluated whole, with Rz = Rt);
- Ra, Rq over the evaluation length; Rz the mean over the whole sampling lengths of the
  largest peak-to-valley height in each (Rz = Rp + Rv); Rt over the evaluation length; Wa, Wt
  the same on the waviness profile;
- lambda_c by ISO 4288's table for non-periodic profiles (Ra 0.006-0.02 um: 0.08 mm, 0.02-0.1:
  0.25 mm, 0.1-2: 0.8 mm, 2-10: 2.5 mm, above: 8 mm), from the smallest cut-off up, or given;
  lambda_s from ISO 3274 (2.5 um up to lambda_c 0.8 mm, 8 um at 2.5 mm, 25 um at 8 mm).

Roundness (ISO 12181-1/-2): the least-squares reference circle (LSCI; the limacon fit, exact
to first order in eccentricity over radius), a Gaussian filter of ``upr`` undulations per
revolution (50 % transmission at ``upr``, default 50), RONt = peak-to-valley of the filtered
deviation from the LSCI; the harmonic spectrum is the amplitude of each UPR of the unfiltered
deviation.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from microlathe_sim.errors import MicrolatheError
from microlathe_sim.machining.surface import Surface

ALPHA = math.sqrt(math.log(2) / math.pi)
"""ISO 16610-21's constant of the Gaussian weighting function (0.4697)."""
CUTOFFS_UM = (80.0, 250.0, 800.0, 2500.0, 8000.0)
"""The standard lambda_c series [um]."""
RA_RANGES_UM = ((0.006, 0.02), (0.02, 0.1), (0.1, 2.0), (2.0, 10.0), (10.0, 80.0))
"""ISO 4288 Table 1 (non-periodic profiles): the Ra range of each cut-off [um]."""
LAMBDA_S_UM = {80.0: 2.5, 250.0: 2.5, 800.0: 2.5, 2500.0: 8.0, 8000.0: 25.0}
"""ISO 3274: the lambda_s cut-off that goes with each lambda_c [um]."""
SAMPLING_LENGTHS = 5
"""The standard evaluation length, in sampling lengths."""


TRUNCATE = 6.0
"""The Gaussian weighting function is cut at this many standard deviations."""
DIRECT_MAX = 2_000_000
"""Up to this many multiply-adds a profile the filter is a direct sum, beyond it an FFT
convolution (the same weights and the same end padding: equal to rounding)."""


def gaussian_mean_line(y: np.ndarray, dx_um: float, cutoff_um: float) -> np.ndarray:
    """The Gaussian filter's mean line of ``y`` along its last axis (ISO 16610-21), cut-off
    ``cutoff_um``; the ends (half a cut-off) are unreliable and left out by the callers.
    The weights are scipy.ndimage.gaussian_filter1d's (normalised, cut at :data:`TRUNCATE`
    sigma, the ends padded with the end values); a long kernel on a fine grid (lambda_c 0.8 mm
    at 10 nm: 3e5 weights) is convolved by FFT instead of summed point by point."""
    from scipy.ndimage import gaussian_filter1d

    y = np.asarray(y, dtype=float)
    sigma = ALPHA * cutoff_um / math.sqrt(2 * math.pi) / dx_um  # s(x) as a normal density
    radius = int(TRUNCATE * sigma + 0.5)
    if (2 * radius + 1) * y.shape[-1] <= DIRECT_MAX:
        return gaussian_filter1d(y, sigma, mode="nearest", truncate=TRUNCATE)
    from scipy.signal import fftconvolve

    x = np.arange(-radius, radius + 1, dtype=float)
    w = np.exp(-0.5 * (x / sigma) ** 2)
    w /= w.sum()
    pad = [(0, 0)] * (y.ndim - 1) + [(radius, radius)]
    padded = np.pad(y, pad, mode="edge")
    return fftconvolve(padded, w.reshape((1,) * (y.ndim - 1) + (-1,)), mode="valid", axes=-1)


def gaussian_transmission(wavelength_um, cutoff_um: float):
    """Share of a sine's amplitude that the Gaussian mean line keeps."""
    return np.exp(-math.pi * (ALPHA * cutoff_um / np.asarray(wavelength_um, dtype=float)) ** 2)


@dataclass
class ProfileParameters:
    """ISO 21920 profile parameters of one generatrix [um], and how they were evaluated."""

    ra_um: float
    rq_um: float
    rz_um: float
    rt_um: float
    wa_um: float
    wt_um: float
    lambda_c_um: float
    lambda_s_um: float
    evaluation_length_um: float
    sampling_lengths: int
    standard_length: bool
    roughness_um: np.ndarray = field(repr=False)
    waviness_um: np.ndarray = field(repr=False)


def lambda_s_for(lambda_c_um: float) -> float:
    return LAMBDA_S_UM.get(lambda_c_um, lambda_c_um / 300.0)


def profile_parameters(deviation_um, dx_um: float, *, lambda_c_um: float | None = None,
                       lambda_s_um: float | None = None) -> ProfileParameters:
    """The parameters of a primary profile sampled every ``dx_um`` (see the module's text)."""
    y = np.asarray(deviation_um, dtype=float)
    length = dx_um * (y.size - 1)
    if lambda_c_um is None:
        lambda_c_um = choose_cutoff(y, dx_um)
    if lambda_s_um is None:
        lambda_s_um = lambda_s_for(lambda_c_um)
    if y.size < 5:
        raise MicrolatheError(f"a profile needs at least 5 points, got {y.size}")
    x = dx_um * np.arange(y.size)
    form = np.polyval(np.polyfit(x, y, 1), x)  # least-squares line: the form
    p = y - form
    if lambda_s_um > 2 * dx_um:
        p = gaussian_mean_line(p, dx_um, lambda_s_um)
    w = gaussian_mean_line(p, dx_um, lambda_c_um)
    r = p - w
    # half a cut-off left out at each end; a traverse too short for that (at most 1.5
    # cut-offs) is evaluated whole, and says so (no sampling length, not standard)
    trim = int(round(0.5 * lambda_c_um / dx_um)) if length > 1.5 * lambda_c_um else 0
    r_e, w_e = r[trim:y.size - trim], w[trim:y.size - trim]
    evaluation = dx_um * (r_e.size - 1)
    per = int(round(lambda_c_um / dx_um))
    n = r_e.size // per if trim else 0
    if n >= 1:
        rz = float(np.mean([np.ptp(r_e[i * per:(i + 1) * per]) for i in range(n)]))
    else:
        rz = float(np.ptp(r_e))
    w_c = w_e - w_e.mean()
    return ProfileParameters(
        ra_um=float(np.mean(np.abs(r_e))), rq_um=float(np.sqrt(np.mean(r_e ** 2))), rz_um=rz,
        rt_um=float(np.ptp(r_e)), wa_um=float(np.mean(np.abs(w_c))), wt_um=float(np.ptp(w_c)),
        lambda_c_um=float(lambda_c_um), lambda_s_um=float(lambda_s_um),
        evaluation_length_um=float(evaluation), sampling_lengths=int(n),
        standard_length=n >= SAMPLING_LENGTHS, roughness_um=r_e, waviness_um=w_e)


def choose_cutoff(deviation_um, dx_um: float) -> float:
    """ISO 4288's choice for a non-periodic profile: from the smallest cut-off up, the first
    whose Ra (measured with it) lies in its range or below; the largest that the profile's
    length allows when the roughness is larger than that."""
    y = np.asarray(deviation_um, dtype=float)
    length = dx_um * (y.size - 1)
    fits = [c for c in CUTOFFS_UM if length > 1.5 * c] or [CUTOFFS_UM[0]]
    for c in fits:
        ra = profile_parameters(y, dx_um, lambda_c_um=c).ra_um
        lo, hi = RA_RANGES_UM[CUTOFFS_UM.index(c)]
        if ra <= hi:
            return c
    return fits[-1]


@dataclass
class RoundnessParameters:
    """ISO 12181 roundness of one section: deviations from the LSCI [um]."""

    ront_um: float
    upr: int
    lsci_radius_um: float
    eccentricity_um: float
    harmonics_um: np.ndarray = field(repr=False)  # amplitude of UPR k at index k
    filtered_um: np.ndarray = field(repr=False)


def roundness_parameters(radius_um, *, upr: int = 50) -> RoundnessParameters:
    """RONt of a section sampled at ``n`` equal angles (theta_i = 2 pi i / n)."""
    r = np.asarray(radius_um, dtype=float)
    n = r.size
    if n < 8:
        raise MicrolatheError(f"a roundness section needs at least 8 points, got {n}")
    if not 1 <= upr < n // 2:
        raise MicrolatheError(f"--upr must be between 1 and {n // 2 - 1} for {n} points per "
                              f"revolution, got {upr}")
    th = 2 * math.pi * np.arange(n) / n
    basis = np.column_stack([np.ones(n), np.cos(th), np.sin(th)])
    (r0, a, b), *_ = np.linalg.lstsq(basis, r, rcond=None)
    dev = r - basis @ np.array([r0, a, b])
    spec = np.fft.rfft(dev)
    harmonics = 2 * np.abs(spec) / n
    harmonics[0] = abs(spec[0]) / n
    if n % 2 == 0:
        harmonics[-1] = abs(spec[-1]) / n  # the Nyquist term has no mirror image
    k = np.arange(spec.size)
    filtered = np.fft.irfft(spec * np.exp(-math.pi * (ALPHA * k / upr) ** 2), n)
    return RoundnessParameters(ront_um=float(np.ptp(filtered)), upr=int(upr),
                               lsci_radius_um=float(r0), eccentricity_um=float(math.hypot(a, b)),
                               harmonics_um=harmonics, filtered_um=filtered)


@dataclass
class SurfaceMetrics:
    """Means over the measured generatrices, the median section's roundness, and the data."""

    ra_um: float
    rq_um: float
    rz_um: float
    rt_um: float
    wa_um: float
    wt_um: float
    lambda_c_mm: float
    lambda_s_um: float
    evaluation_length_mm: float
    sampling_lengths: int
    standard_length: bool
    roundness_um: float
    roundness_max_um: float
    roundness_upr: int
    eccentricity_um: float
    harmonics_um: list
    diameter_error_um: float
    evaluated_from_um: float
    evaluated_to_um: float
    generatrix_deg: list = field(default_factory=list)
    section_a_um: list = field(default_factory=list)
    profile_a_um: np.ndarray = field(default=None, repr=False)
    profiles_um: np.ndarray = field(default=None, repr=False)  # (generatrices, points)
    sections_um: np.ndarray = field(default=None, repr=False)  # (sections, angles)

    def summary(self) -> dict:
        """The JSON figures (no arrays)."""
        keep = ("ra_um", "rq_um", "rz_um", "rt_um", "wa_um", "wt_um", "lambda_c_mm",
                "lambda_s_um", "evaluation_length_mm", "sampling_lengths", "standard_length",
                "roundness_um", "roundness_max_um", "roundness_upr", "eccentricity_um",
                "harmonics_um", "diameter_error_um", "generatrix_deg", "section_a_um")
        return {k: getattr(self, k) for k in keep}


def surface_metrics(surface: Surface, nominal_um: np.ndarray, cut_range: tuple[float, float],
                    *, margin_um: float, lambda_c_mm: float | None = None,
                    lambda_s_um: float | None = None, upr: int = 50,
                    generatrices: int = 8, sections: int = 9) -> SurfaceMetrics:
    """Profile parameters along ``generatrices`` equally spaced angles and roundness at
    ``sections`` equally spaced axial positions, over the cut (``cut_range``, less
    ``margin_um`` at each end: the traverse).

    ``nominal_um`` is the programmed surface (shape (n_a,)): the envelope of the tool nose swept
    continuously along the programmed path. Diameter error: twice the mean radius deviation
    from the nominal over the traverse.
    """
    a = surface.a_um
    lo, hi = max(cut_range[0], 0.0) + margin_um, cut_range[1] - margin_um
    sel = (a >= lo) & (a <= hi)
    if np.count_nonzero(sel) < 5:
        raise MicrolatheError("the cut is too short to evaluate a surface (less than the nose "
                              "radius away from its ends)")
    r = surface.r[:, sel]
    dev = r - nominal_um[sel][None, :]
    rows = np.unique(np.round(np.arange(generatrices) * surface.n_theta / generatrices)
                     .astype(int) % surface.n_theta)
    lam = None if lambda_c_mm is None else 1000.0 * lambda_c_mm
    params = [profile_parameters(dev[i], surface.da_um, lambda_c_um=lam,
                                 lambda_s_um=lambda_s_um) for i in rows]
    if lam is None:  # one cut-off for every generatrix: the most common choice
        choices = [p.lambda_c_um for p in params]
        lam = max(set(choices), key=choices.count)
        params = [p if p.lambda_c_um == lam else
                  profile_parameters(dev[i], surface.da_um, lambda_c_um=lam,
                                     lambda_s_um=lambda_s_um)
                  for p, i in zip(params, rows, strict=True)]
    cols = np.unique(np.round(np.linspace(0, r.shape[1] - 1, sections + 2)[1:-1]).astype(int))
    rounds = [roundness_parameters(r[:, j], upr=upr) for j in cols]
    ront = np.array([q.ront_um for q in rounds])
    med = int(np.argsort(ront)[len(ront) // 2])
    p0 = params[0]

    def mean(key: str) -> float:
        return float(np.mean([getattr(p, key) for p in params]))

    return SurfaceMetrics(
        ra_um=mean("ra_um"), rq_um=mean("rq_um"), rz_um=mean("rz_um"), rt_um=mean("rt_um"),
        wa_um=mean("wa_um"), wt_um=mean("wt_um"), lambda_c_mm=lam / 1000.0,
        lambda_s_um=p0.lambda_s_um, evaluation_length_mm=p0.evaluation_length_um / 1000.0,
        sampling_lengths=p0.sampling_lengths, standard_length=p0.standard_length,
        roundness_um=float(ront[med]), roundness_max_um=float(ront.max()), roundness_upr=upr,
        eccentricity_um=rounds[med].eccentricity_um,
        harmonics_um=[float(v) for v in rounds[med].harmonics_um[:2 * upr + 1]],
        diameter_error_um=float(2 * np.mean(dev)),
        evaluated_from_um=float(lo), evaluated_to_um=float(hi),
        generatrix_deg=[float(360.0 * i / surface.n_theta) for i in rows],
        section_a_um=[float(a[sel][j]) for j in cols],
        profile_a_um=a[sel], profiles_um=dev[rows],
        sections_um=(r[:, cols] - nominal_um[sel][cols][None, :]).T)
