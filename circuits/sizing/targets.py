"""The thesis's targets for every calculator (:data:`THESIS_TARGETS`)."""
from __future__ import annotations

from types import MappingProxyType
from typing import Mapping






# --------------------------------------------------------------------------------------------
# Thesis targets
# --------------------------------------------------------------------------------------------

# Summer gains -K_sys, with K_sys from Appendix B.3 (Ackermann, poles -2 +/- 1.5i, -10, -10;
# Appendix B.2) on the B.1 plant with hinge damping b = 0.004 (and m = 0.0636 kg, as B.1's code).
_SUMMER_GAINS = (-3.4771377, -4.4720430, -0.07757035, -0.7823157)
#: The same with b = 0 (undamped hinge): the signs flip and the magnitudes change.
SUMMER_GAINS_B0 = (4.8518250, 3.7747971, 0.17769381, 1.0995404)

#: Thesis targets per calculator, ``size_<kind>(**THESIS_TARGETS[kind])``.
THESIS_TARGETS: Mapping[str, Mapping] = MappingProxyType({
    # Appendix A.3, eq. (A.2): R11/R10 = 98.1k/10.0k
    "diffamp": MappingProxyType({"gain": 9.81, "series": "E96"}),
    # Appendix A.3: pot zeroed at mid-travel when the pendulum is upright
    "bridge_balance": MappingProxyType({"beta0_deg": 0.0}),
    # Table 4.3: K_bp K_b = 0.014529 V/deg x 9.81, the slope the thesis's K_sys assumes
    "bridge_slope": MappingProxyType({"slope_v_per_deg": 0.014529 * 9.81}),
    # Appendix A.4 and Table 4.3
    "differentiator": MappingProxyType(
        {"kd_s": 0.0105, "w1_rad_s": 95.9, "w2_rad_s": 352.0, "r_series": "E96", "c_series": "E12"}
    ),
    # Section 4.3.3 / Appendix B.3. The beta gain needs 100k/0.0776 = 1.29 MOhm, beyond the
    # 1 MOhm ceiling of the other calculators, hence the wider range.
    "summer": MappingProxyType(
        {"gains": _SUMMER_GAINS, "rf": 100e3, "series": "E96", "r_range": (1e3, 10e6)}
    ),
    # Appendix A.5: ten times the +0.12 V / -0.08 V dead zone
    "deadzone": MappingProxyType(
        {"v_off_pos": 1.20, "v_off_neg": -0.80, "vs_high": 10.5, "vs_low": -10.5, "series": "E96"}
    ),
    # Appendix A.1: +/-45 deg through a 0.2584 V/rad pot and a x10 amplifier
    "range_reference": MappingProxyType(
        {"angle_limit_deg": 45.0, "pot_gain_v_per_rad": 0.2584, "amp_gain": 10.0, "v_supply": 12.0,
         "series": "E96"}
    ),
})

