"""S-N (Woehler) curves: Basquin with a knee point, Miner variants and scatter.

Definition (amplitudes, not ranges; ``Sa`` in the curve's ``amplitude_unit``, MPa or N)::

    N(Sa) = N_D,P * (Sa / S_D) ** -k1    for Sa >= S_D
    N(Sa) = N_D,P * (Sa / S_D) ** -k2    for Sa <  S_D

and, with a cut-off ``N_L`` (``cutoff_cycles``, e.g. EN 1993-1-9's 1e8), no damage below the
cut-off amplitude ``S_L = S_D (N_L / N_D) ** (-1 / k2)`` (the median curve's amplitude at N_L,
a fixed level whatever ``failure_probability``), with the knee ``(N_D, S_D)`` and the slope
below the knee ``k2`` fixed by the Miner variant:

* ``"original"``   : no damage below the knee (k2 = infinity, endurance limit S_D);
* ``"elementary"`` : k2 = k1 (the Basquin line continued, no endurance limit);
* ``"haibach"``    : k2 = 2 k1 - 1 (Haibach 1970, also FKM guideline);
* ``"custom"``     : k2 given explicitly (kept: :meth:`SNCurve.with_miner` refuses to replace it
  with a named variant's slope).

Scatter: log-normal in N (DIN 50100 / pyLife convention). ``scatter_tn`` is
``T_N = N(P_f = 90 %) / N(P_f = 10 %) >= 1`` (written N_10%/N_90% with survival
probabilities), so ``sigma_log10(N) = log10(T_N) / (2 z_0.9)``, and the curve is shifted in N::

    N_D,P = N_D * T_N ** (z_P / (2 z_0.9)),   z_P = Phi^-1(P)

P = 50 % (default) gives the median curve; T_N = 1 (default) means no scatter.

Range of floats: ``N_D,P`` is computed in log space (``log10 N_D + log10 T_N z_P / (2 z_0.9)``),
so a large scatter at an extreme probability does not overflow or underflow on the way; a curve
whose ``N_D,P`` itself is outside the normal float range is rejected (``ValueError`` naming
``scatter_tn``). The damage of a cycle is evaluated in log space where the direct product would
leave the float range; it is ``inf`` only where the damage itself exceeds the largest float.
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass, replace
from statistics import NormalDist
from typing import Literal, get_args

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ._validation import check_at_least, check_open_unit, check_positive

__all__ = ["AmplitudeUnit", "MinerVariant", "SNCurve"]

MinerVariant = Literal["original", "elementary", "haibach", "custom"]
#: ``"MPa"``: stress amplitude; ``"N"``: force (load) amplitude.
AmplitudeUnit = Literal["MPa", "N"]

_MINER: tuple[str, ...] = get_args(MinerVariant)
_UNITS: tuple[str, ...] = get_args(AmplitudeUnit)
_Z90 = NormalDist().inv_cdf(0.9)
_LOG10_MAX = math.log10(sys.float_info.max)
_LOG10_MIN = math.log10(sys.float_info.min)  # smallest normal float: 1/N_D,P stays finite


@dataclass(frozen=True)
class SNCurve:
    """Basquin S-N curve with a knee, on amplitude (see the module docstring for the formula).

    Parameters
    ----------
    name: identifier reported with every damage result.
    knee_amplitude: S_D, amplitude at the knee, in ``amplitude_unit`` (> 0).
    knee_cycles: N_D, cycles to failure at the knee (> 0).
    k1: Basquin slope above the knee (>= 1).
    miner: Miner variant, fixes the slope below the knee.
    k2: slope below the knee, only with ``miner="custom"`` (>= 1).
    amplitude_unit: ``"MPa"`` (stress-based) or ``"N"`` (load-based).
    scatter_tn: T_N >= 1, life scatter N(90 %)/N(10 %); 1 = none.
    failure_probability: P in (0, 1) at which the curve is evaluated; 0.5 = median.
    illustrative: True for curves that are not measured (reported in every result).
    provenance: where the numbers come from.
    cutoff_cycles: N_L > N_D, the cut-off below which amplitudes do no damage (None: none; needs
    a finite slope below the knee, so not with Miner original, whose knee is the limit).

    Eurocode 3 (EN 1993-1-9) detail category C, given as ranges there: ``knee_amplitude`` =
    (2/5)^(1/3) C / 2 = 0.737 C / 2 at ``knee_cycles`` 5e6, ``k1`` 3, ``miner="custom"``, ``k2`` 5, ``cutoff_cycles``
    1e8 (the curve's amplitude there is the code's Delta sigma_L / 2 = 0.405 C / 2).
    """

    name: str
    knee_amplitude: float
    knee_cycles: float
    k1: float
    miner: MinerVariant = "haibach"
    k2: float | None = None
    amplitude_unit: AmplitudeUnit = "MPa"
    scatter_tn: float = 1.0
    failure_probability: float = 0.5
    illustrative: bool = False
    provenance: str = ""
    cutoff_cycles: float | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name.strip():
            raise ValueError("name: must be a non-empty string")
        set_ = object.__setattr__
        set_(self, "knee_amplitude", check_positive("knee_amplitude", self.knee_amplitude))
        set_(self, "knee_cycles", check_positive("knee_cycles", self.knee_cycles))
        set_(self, "k1", check_at_least("k1", self.k1, 1.0))
        if self.miner not in _MINER:
            raise ValueError(f"miner: must be one of {_MINER}, got {self.miner!r}")
        if self.miner == "custom":
            if self.k2 is None:
                raise ValueError("k2: required when miner='custom'")
            set_(self, "k2", check_at_least("k2", self.k2, 1.0))
        elif self.k2 is not None:
            raise ValueError(
                f"k2: only used with miner='custom' (miner={self.miner!r} fixes the slope "
                "below the knee); leave it None"
            )
        if self.amplitude_unit not in _UNITS:
            raise ValueError(f"amplitude_unit: must be one of {_UNITS}, got {self.amplitude_unit!r}")
        set_(self, "scatter_tn", check_at_least("scatter_tn", self.scatter_tn, 1.0))
        set_(
            self,
            "failure_probability",
            check_open_unit("failure_probability", self.failure_probability),
        )
        log_nd = self.log10_knee_cycles_at_probability
        if not _LOG10_MIN <= log_nd <= _LOG10_MAX:
            raise ValueError(
                f"scatter_tn: T_N = {self.scatter_tn:g} at failure_probability = {self.failure_probability:g} "
                f"shifts the knee to N_D,P = 10^{log_nd:.1f} cycles, outside the range of a float "
                "(a scatter or a probability this extreme describes no usable curve)"
            )
        if self.cutoff_cycles is not None:
            set_(self, "cutoff_cycles", check_positive("cutoff_cycles", self.cutoff_cycles))
            assert self.cutoff_cycles is not None
            if not self.cutoff_cycles > self.knee_cycles:
                raise ValueError(
                    f"cutoff_cycles: must lie beyond the knee ({self.knee_cycles:g} cycles), got {self.cutoff_cycles:g}"
                )
            if math.isinf(self.slope_below_knee):
                raise ValueError(
                    "cutoff_cycles: Miner 'original' does no damage below the knee already (the knee is the "
                    "limit); a cut-off needs a slope below the knee (elementary, haibach or a custom k2)"
                )
        if not isinstance(self.illustrative, bool):
            raise ValueError("illustrative: must be a bool")
        if not isinstance(self.provenance, str):
            raise ValueError("provenance: must be a string")

    @property
    def slope_below_knee(self) -> float:
        """k2 implied by the Miner variant (``inf`` for Miner original)."""
        if self.miner == "original":
            return math.inf
        if self.miner == "elementary":
            return self.k1
        if self.miner == "haibach":
            return 2.0 * self.k1 - 1.0
        assert self.k2 is not None  # enforced in __post_init__
        return self.k2

    @property
    def cutoff_amplitude(self) -> float:
        """S_L: the amplitude below which a cycle does no damage (0 without a cut-off; S_D for
        Miner original)."""
        if math.isinf(self.slope_below_knee):
            return self.knee_amplitude
        if self.cutoff_cycles is None:
            return 0.0
        return self.knee_amplitude * (self.cutoff_cycles / self.knee_cycles) ** (-1.0 / self.slope_below_knee)

    @property
    def _life_exponent(self) -> float:
        """z_P / (2 z_0.9): the power of T_N that shifts N to ``failure_probability``."""
        return NormalDist().inv_cdf(self.failure_probability) / (2.0 * _Z90)

    @property
    def life_factor(self) -> float:
        """N at ``failure_probability`` divided by the median N (1 at P = 50 % or T_N = 1);
        ``inf`` or 0 where the factor alone leaves the float range (N_D,P may not: it is
        computed in log space)."""
        try:
            return float(self.scatter_tn**self._life_exponent)
        except OverflowError:
            return math.inf

    @property
    def log10_knee_cycles_at_probability(self) -> float:
        """log10 N_D,P, computed without leaving the float range."""
        return math.log10(self.knee_cycles) + math.log10(self.scatter_tn) * self._life_exponent

    @property
    def knee_cycles_at_probability(self) -> float:
        """N_D,P: the knee's cycle number shifted to ``failure_probability`` (a normal float,
        checked when the curve is made)."""
        direct = self.knee_cycles * self.life_factor
        if sys.float_info.min <= direct < math.inf:
            return direct
        return float(10.0**self.log10_knee_cycles_at_probability)

    def damage_per_cycle(self, amplitude: ArrayLike) -> NDArray[np.float64]:
        """Damage 1/N(Sa) of one cycle at each amplitude (0 below the knee for Miner original and below
        the cut-off amplitude with ``cutoff_cycles``;
        ``inf`` where the damage exceeds the largest float, see the module docstring)."""
        sa = np.asarray(amplitude, dtype=np.float64)
        if not np.isfinite(sa).all() or (sa < 0).any():
            raise ValueError("amplitude: must be finite and >= 0")
        ratio = sa / self.knee_amplitude
        above = ratio >= 1.0
        k2 = self.slope_below_knee
        nd = self.knee_cycles_at_probability
        with np.errstate(over="ignore", under="ignore"):
            below = np.zeros_like(ratio) if math.isinf(k2) else np.power(ratio, k2)
            d = np.asarray(np.where(above, np.power(ratio, self.k1), below) / nd, dtype=np.float64)
        # where the power left the float range (inf, or 0 for a nonzero amplitude with a finite
        # slope) or the division lost digits, evaluate in log space instead
        slope = np.where(above, self.k1, k2)
        redo = (ratio > 0.0) & np.isfinite(slope) & ~((d >= sys.float_info.min) & (d < math.inf))
        if redo.any():
            with np.errstate(over="ignore", under="ignore"):
                log10_d = slope[redo] * np.log10(ratio[redo]) - self.log10_knee_cycles_at_probability
                d[redo] = np.power(10.0, log10_d)
        if self.cutoff_cycles is not None:
            d[sa < self.cutoff_amplitude] = 0.0
        return d

    def cycles_to_failure(self, amplitude: ArrayLike) -> NDArray[np.float64]:
        """N(Sa) at ``failure_probability`` (``inf`` where a cycle does no damage)."""
        d = self.damage_per_cycle(amplitude)
        with np.errstate(divide="ignore"):
            return 1.0 / d

    def with_miner(self, miner: MinerVariant, k2: float | None = None) -> SNCurve:
        """The same curve with another Miner variant (``k2`` only for ``"custom"``).

        A curve with its own ``k2`` (``miner="custom"``) keeps it: switching it to a named variant
        would silently discard the given slope, so that raises ``ValueError`` naming ``miner``;
        replace the slope explicitly with ``with_miner("custom", k2=...)``.
        """
        if self.miner == "custom" and miner != "custom":
            named = replace(self, miner=miner, k2=None, cutoff_cycles=None)  # its slope only (a cut-off may not fit it)
            raise ValueError(
                f"miner: curve {self.name!r} gives its own slope below the knee, k2 = {self.k2:g}; "
                f"Miner {miner!r} would replace it (k2 = {named.slope_below_knee:g}): "
                "keep the curve's k2 (no Miner override) or give the curve without k2"
            )
        return replace(self, miner=miner, k2=k2)

    def at_probability(self, failure_probability: float) -> SNCurve:
        """The same curve evaluated at another failure probability."""
        return replace(self, failure_probability=failure_probability)
