"""Mean-stress corrections: amplitude Sa at mean Sm -> equivalent zero-mean amplitude Sa_eq.

Standard forms (Sa amplitude, Sm mean, Smax = Sm + Sa, Su ultimate strength, all in the S-N
curve's unit, MPa for a stress curve or N for a load curve):

* ``"none"``    : Sa_eq = Sa
* ``"goodman"`` : Sa_eq = Sa / (1 - Sm/Su)                      (Goodman 1899)
* ``"gerber"``  : Sa_eq = Sa / (1 - (Sm/Su)^2)                  (Gerber 1874)
* ``"swt"``     : Sa_eq = sqrt(Smax * Sa)                       (Smith, Watson, Topper 1970)
* ``"walker"``  : Sa_eq = Smax^(1 - gamma) * Sa^gamma, 0 < gamma <= 1   (Walker 1970)

The S-N curve is then read as the fully reversed (R = -1, zero-mean) curve.

Treatment of special cases (chosen, conservative where a choice exists):

* Compressive mean (Sm < 0), Goodman and Gerber: no credit, Sm is taken as 0 (Sa_eq = Sa). The
  Gerber parabola would otherwise penalise compression like tension.
* SWT and Walker use Smax directly, so a compressive mean lowers Sa_eq as the forms say; a cycle
  with Smax <= 0 (entirely in compression, or a slack dropper) does **no damage** (Sa_eq = 0).
* Sm >= Su with Goodman or Gerber: the correction is undefined (static failure), so
  :meth:`MeanStressCorrection.equivalent_amplitude` raises ``ValueError``; it does not return an
  infinite damage that would hide a wrong input.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal, get_args

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ._validation import check_positive

__all__ = ["MeanStressCorrection", "MeanStressMethod"]

MeanStressMethod = Literal["none", "goodman", "gerber", "swt", "walker"]
_METHODS: tuple[str, ...] = get_args(MeanStressMethod)


@dataclass(frozen=True)
class MeanStressCorrection:
    """Mean-stress correction and its parameters.

    ``ultimate`` (Su, in the S-N curve's unit) is required by, and only allowed with, Goodman and
    Gerber; ``walker_gamma`` (0 < gamma <= 1; 0.5 is SWT, 1 leaves Sa as it is, but a cycle entirely in
    compression, Smax <= 0, still does no damage, as with every exponent) likewise for Walker.
    """

    method: MeanStressMethod = "none"
    ultimate: float | None = None
    walker_gamma: float | None = None

    def __post_init__(self) -> None:
        if self.method not in _METHODS:
            raise ValueError(f"method: must be one of {_METHODS}, got {self.method!r}")
        if self.method in ("goodman", "gerber"):
            if self.ultimate is None:
                raise ValueError(f"ultimate: required by method={self.method!r}")
            object.__setattr__(self, "ultimate", check_positive("ultimate", self.ultimate))
        elif self.ultimate is not None:
            raise ValueError(f"ultimate: not used by method={self.method!r}; leave it None")
        if self.method == "walker":
            if self.walker_gamma is None:
                raise ValueError("walker_gamma: required by method='walker'")
            gamma = check_positive("walker_gamma", self.walker_gamma)
            if gamma > 1.0:
                raise ValueError(f"walker_gamma: must be in (0, 1], got {gamma!r}")
            object.__setattr__(self, "walker_gamma", gamma)
        elif self.walker_gamma is not None:
            raise ValueError(f"walker_gamma: not used by method={self.method!r}; leave it None")

    def equivalent_amplitude(self, amplitude: ArrayLike, mean: ArrayLike) -> NDArray[np.float64]:
        """Zero-mean equivalent amplitude, elementwise (see the module docstring)."""
        sa = np.asarray(amplitude, dtype=np.float64)
        sm = np.broadcast_to(np.asarray(mean, dtype=np.float64), sa.shape)
        if not (np.isfinite(sa).all() and np.isfinite(sm).all()):
            raise ValueError("amplitude/mean: must be finite")
        if (sa < 0).any():
            raise ValueError("amplitude: must be >= 0")
        if self.method == "none":
            return sa.astype(np.float64, copy=True)
        if self.method in ("goodman", "gerber"):
            su = self.ultimate
            assert su is not None
            if sm.size and sm.max() >= su:
                raise ValueError(
                    f"ultimate: a cycle has mean {sm.max():g} >= ultimate {su:g} "
                    f"({self.method} undefined: static failure, or ultimate in the wrong unit)"
                )
            ratio = np.maximum(sm, 0.0) / su
            return sa / (1.0 - ratio) if self.method == "goodman" else sa / (1.0 - ratio**2)
        smax = sm + sa
        positive = smax > 0.0
        smax_pos = np.where(positive, smax, 0.0)
        if self.method == "swt":
            out = np.sqrt(smax_pos * sa)
        else:
            gamma = self.walker_gamma
            assert gamma is not None
            out = np.power(smax_pos, 1.0 - gamma) * np.power(sa, gamma)
        return np.where(positive, out, 0.0)
