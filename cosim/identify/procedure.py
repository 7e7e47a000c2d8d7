"""The bench procedure of each experiment, as a lab runs it (shown by ``pendulab identify --help``
and in the report)."""
from __future__ import annotations

__all__ = ["PROCEDURES"]

PROCEDURES = {
    "swing": (
        "swing - the hinge damping b (and the pendulum's inertia about the hinge, from the period, with m "
        "and L from the config: weigh the pendulum, and find L by balancing it on an edge). Hold the base still at alpha = 0 (the position "
        "controller of Appendix A.2, or clamp the load inertia); motor amplifier off. Turn the pendulum "
        "down so it hangs, lift it 20-40 deg and let go; do not push. Record t_s and beta_pot_v (the "
        "beta pot's wiper; beta_v, the bridge output, only if it stays inside its range), and alpha_v "
        "to show the base stayed put, from before the release until the pendulum hangs still (at least "
        "2 s after the last visible motion; 5-10 s in all), at 100 Hz or faster (1 kHz is plenty). "
        "Repeat 3 times."),
    "ramp": (
        "ramp - the motor's dead zone each way (Appendix A.5), T_f and c. Remove the pendulum, keep "
        "its bracket on, hanging down (alpha = 180 deg, so the unpowered base rests); range limit "
        "armed. Drive the servo amplifier's input with a slow triangle from a signal generator, "
        "about 0.05 V/s, through 0 to past the break-away each way (Appendix A.5: +0.12 V / -0.08 V; "
        "about +/-0.18 V, so the bracket swings out 30-60 deg and never over the top). Record t_s, "
        "servo_v, alpha_v and tach_v for two full cycles (about 30 s) at 200 Hz or faster."),
    "step": (
        "step - K_a K_m / I, which the slow ramp cannot separate from the friction. Same set-up as "
        "the ramp (pendulum off, bracket hanging down). Apply pulses of about +/-0.35 V at the servo "
        "input, 0.4 s long, 3 s apart, alternating in sign (the base turns one or two revolutions "
        "and comes to rest). Record t_s, servo_v, alpha_v and tach_v for 4 pulses or more (about "
        "12 s) at 200 Hz or faster."),
}
