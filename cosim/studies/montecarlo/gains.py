"""From a sample's measured figures to its realised gains, poles and closed-loop amplitude."""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from pendulab.cosim.config import RigConfig

from pendulab.cosim.studies.montecarlo.sampling import STATES
from pendulab.cosim.studies.montecarlo.samples import SampleOutcome, _first_line

# -- from figures to gains, poles and amplitudes -----------------------------------------------------

def _sensor_design(rig) -> np.ndarray:
    return np.array([rig.Kp, rig.Kt, rig.Kbp * rig.Kb, rig.Kbp * rig.Kb * rig.Kd])  # Appendix B.3


def realised_gains(outcome: SampleOutcome, rig) -> np.ndarray:
    """K_realised [N m/rad, N m s/rad, N m/rad, N m s/rad] from one sample's measured figures.

    -Ka Km e g_i s_i, with e the range limit's measured gain into the servo input (its series
    resistor against the amplifier's input resistance), g_i the summer's measured gains and s_i
    the sensor chain (module docstring). The differentiator's inversion is taken as undone before
    the summer, as Appendix B.3 intends (``pendulab.cosim.loop.measured.MeasuredChain.effective_K`` with
    ``as_wired=False``). NaN for a failed sample.
    """
    if not outcome.ok:
        return np.full(4, np.nan)
    f = outcome.figures
    g = np.array([f["summer"][f"gain_{s}"] for s in STATES])
    bridge_v_per_rad = f["bridge"]["gain_v_per_deg"] * 180.0 / math.pi
    sensor = np.array([rig.Kp, rig.Kt, bridge_v_per_rad, bridge_v_per_rad * f["differentiator"]["kd_s"]])
    enabled = f["range_limit"]["enabled_gain_v_per_v"]  # its series resistor into the servo input
    return -rig.Ka * rig.Km * enabled * g * sensor


def _poles(K: np.ndarray, model: str, rig) -> np.ndarray:
    from pendulab.cosim.controller.design import linear_model

    lin = linear_model(model, rig)
    out = np.full(K.shape, np.nan + 0j, dtype=complex)
    ok = np.all(np.isfinite(K), axis=1)
    if ok.any():
        M = lin.A[None, :, :] - lin.B[None, :, None] * K[ok][:, None, :]
        out[ok] = np.sort_complex(np.linalg.eigvals(M))
    return out


COSIM_T_END_S = 20.0  # [s] long enough for Figure 6-2's limit cycle to settle
BATCH_CHUNK = 2000    # variants per batched loop (memory: about 35 kB of state per variant at 20 ms)


@dataclass(frozen=True)
class CosimSpec:
    """The closed loop each sample runs on its own measured circuits (:mod:`pendulab.cosim.loop`).

    Fidelity ``"measured"``: the sample's bridge map, differentiator fit, summer gains, range
    limit and servo divider, on the configuration's plant and friction (``deadzone_fraction`` of
    T_f), from alpha = 0.02 rad (Figure 6-1), for ``loop.t_end_s``. The amplitude is max |alpha|
    over the second half of the run (up to a fall).

    ``summer_targets`` are the gains the loop's design asks of the summer (-K_sys): the measured
    gains are handed to the loop as ratios to them, so that a sample's part drift is seen (the
    analysis's own comparison rows hold the perturbed parts' gains, which would hide it).
    """

    loop: Any                 # pendulab.cosim.loop.LoopConfig
    summer_targets: tuple

    @classmethod
    def for_config(cls, config: RigConfig, t_end_s: float = COSIM_T_END_S) -> "CosimSpec":
        # the configuration's own loop (its controller: the summer's parts, or K at its poles); each
        # sample's characteristics stand for the circuits
        base = config.loop_config(fidelity="measured", model=config.design_model, circuits=None, t_end_s=t_end_s,
                                  integral_gain=0.0)
        return cls(base, tuple(-float(k) for k in config.kz_sys))

    def describe(self) -> str:
        c = self.loop
        return (f"pendulab.cosim.loop.simulate per sample, fidelity measured, {c.model} plant, {c.friction} "
                f"{100 * c.deadzone_fraction:g} % of Tf, {c.t_end_s:g} s from alpha = {c.x0[0]:g} rad")

    def _chars(self, characteristics: dict) -> dict:
        """The sample's characteristics with the summer's gains compared with ``summer_targets``."""
        chars = dict(characteristics)
        summer = dict(chars["summer"])
        names = [f"gain_{s}" for s in STATES]
        summer["comparisons"] = [dict(row, target=self.summer_targets[names.index(row["quantity"])])
                                 if row.get("quantity") in names else row for row in summer.get("comparisons", [])]
        chars["summer"] = summer
        return chars

    @staticmethod
    def _fields(r) -> dict:
        return {"alpha_amplitude_deg": float(r.summary()["alpha_amplitude_deg"]), "fell": bool(r.fell),
                "fell_reason": r.fell_reason}

    def run(self, characteristics: dict) -> dict:
        """SampleOutcome fields: alpha_amplitude_deg, fell, fell_reason (or cosim_error)."""
        from pendulab.cosim.loop import simulate

        try:
            r = simulate(self.loop.replace(characteristics=self._chars(characteristics)))
        except Exception as exc:  # noqa: BLE001 - the measurement stands; the loop could not run
            return {"cosim_error": _first_line(exc)}
        return self._fields(r)

    def run_batch(self, characteristics: Sequence[dict], chunk: int = BATCH_CHUNK) -> list[dict]:
        """:meth:`run` for many samples, their loops integrated together
        (:func:`pendulab.cosim.loop.simulate_batch`, each variant on its own measured chain), at
        most ``chunk`` at a time. A sample whose characteristics the loop cannot read gets its
        ``cosim_error``, as alone; if a batch fails as a whole its samples run one by one."""
        from pendulab.cosim.loop import simulate_batch
        from pendulab.cosim.loop.measured import MeasuredChain

        out: list = [None] * len(characteristics)
        cfgs, where = [], []
        for k, ch in enumerate(characteristics):
            chars = self._chars(ch)
            try:
                MeasuredChain.from_analysis(chars)
            except Exception as exc:  # noqa: BLE001 - as run() would report it
                out[k] = {"cosim_error": _first_line(exc)}
                continue
            cfgs.append(self.loop.replace(characteristics=chars))
            where.append(k)
        for j in range(0, len(cfgs), chunk):
            part, ks = cfgs[j:j + chunk], where[j:j + chunk]
            try:
                b = simulate_batch(part, traces=False)
            except Exception:  # noqa: BLE001 - one by one, each sample with its own error
                for k in ks:
                    out[k] = self.run(characteristics[k])
                continue
            for i, k in enumerate(ks):
                out[k] = self._fields(b.result(i))
        return out


def _fallback_amplitudes(outcomes: Sequence[SampleOutcome], config: RigConfig,
                         t_end_s: float = COSIM_T_END_S) -> tuple[list, str]:
    """ADAPTER for a tree without :mod:`pendulab.cosim.loop`: u = -K_realised x on the linear model."""
    ok = [i for i, o in enumerate(outcomes) if o.ok]
    K = np.array([realised_gains(outcomes[i], config.rig) for i in ok]).reshape(-1, 4)
    a, dv = _linear_amplitudes(K, config, t_end_s)
    out = list(outcomes)
    for j, i in enumerate(ok):
        out[i] = dataclasses.replace(out[i], alpha_amplitude_deg=float(a[j]), fell=bool(dv[j]),
                                     fell_reason="diverged" if dv[j] else None)
    return out, (f"linear {config.design_model} model with K_realised (RK4, 1 ms), {t_end_s:g} s "
                 f"from alpha = 0.02 rad")


def _linear_amplitudes(K, config, t_end_s, dt_s=1e-3, x0=(0.02, 0.0, 0.0, 0.0)):
    """Fallback: u = -K x on the linear model, friction on the torque, RK4; (amplitude, diverged)."""
    from pendulab.cosim.controller.design import linear_model
    from pendulab.cosim.plant.motor import friction_model

    lin = linear_model(config.design_model, config.rig)
    fric = friction_model(config.friction_model, config.deadzone_fraction, config.rig,
                          asymmetric=config.asymmetric_deadzone)
    A, B = lin.A, lin.B
    x = np.tile(np.asarray(x0, dtype=float), (K.shape[0], 1))
    alive = np.ones(K.shape[0], dtype=bool)
    peak = np.zeros(K.shape[0])
    steps = int(round(t_end_s / dt_s))

    def f(x):
        u = -np.einsum("ij,ij->i", K, x)
        return x @ A.T + fric.net_torque(u, x, lin)[:, None] * B[None, :]

    for k in range(steps):
        k1 = f(x)
        k2 = f(x + 0.5 * dt_s * k1)
        k3 = f(x + 0.5 * dt_s * k2)
        k4 = f(x + dt_s * k3)
        x = np.where(alive[:, None], x + dt_s / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4), x)
        a = np.abs(x[:, 0])
        blown = alive & ~(a < math.pi / 2)
        alive &= ~blown
        x[blown] = 0.0
        if k >= steps // 2:
            peak = np.maximum(peak, np.where(alive, a, 0.0))
    return np.where(alive, np.degrees(peak), np.inf), ~alive

