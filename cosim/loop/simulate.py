"""Entry points of the closed loop: :func:`simulate` (any fidelity) and :func:`simulate_batch`."""
from __future__ import annotations


import numpy as np


from pendulab.cosim.loop.loopconfig import LoopConfig
from pendulab.cosim.loop.results import BatchResult, CosimResult


def _run(*args, **kw):
    # the compiled kernel (numba, 0.35 s to import) loads at the first run, not with the package
    from pendulab.cosim.loop.kernels import _run as run

    return run(*args, **kw)


def simulate(config: LoopConfig, progress=None) -> CosimResult:
    """Run one closed loop (any fidelity).

    Parameters
    ----------
    config : LoopConfig
    progress : callable, optional
        ``spice``: called ``(exchanges done, exchanges in all)`` as the lock-step run goes
        (:class:`pendulab.progress.ProgressBar` takes it); the other fidelities take no time to speak of.

    Returns
    -------
    CosimResult

    Raises
    ------
    ValueError
        Bad configuration (also from the measured characteristics).
    RuntimeError
        ``spice`` when :mod:`pendulab.cosim.loop.lockstep` is not available, or ngspice fails.
    """
    if not isinstance(config, LoopConfig):
        raise ValueError(f"config must be a LoopConfig, got {config!r}")
    if config.fidelity == "spice":
        try:
            from pendulab.cosim.loop.lockstep import run_spice
        except ImportError as exc:
            raise RuntimeError(f"the spice fidelity needs pendulab.cosim.loop.lockstep (the ngspice lock-step loop), "
                               f"which is not available: {exc}") from None
        return run_spice(config, progress=progress)
    return _run([config])


def simulate_batch(configs, traces: bool = True, state_dtype=np.float64, specialise=None, **variants) -> BatchResult:
    """Run many variants of the ``ideal`` or ``measured`` loop at once.

    Parameters
    ----------
    configs : LoopConfig or sequence of LoopConfig
        The runs; or one config with ``variants``.
    traces : bool
        Keep the torque and servo-voltage traces (``False``: the states only, 4/7 of the memory).
    state_dtype : numpy dtype
        How the states are stored (they are integrated in float64 either way): ``np.float32``
        halves the memory of a large batch (100,000 variants of 10 s at 20 ms: 0.8 GB instead
        of 1.6 GB) at 1e-7 relative in what is read back.
    specialise : bool or None
        Run on a kernel compiled for this batch's options as constants (True), on the general
        kernel (False), or (None, the default) specialised from
        :data:`pendulab.cosim.loop.kernels.SPECIALISE_FROM` variant-steps (variants times steps;
        40,000 variants of 10 s at 20 ms). The rows are the same bit for bit either way; the
        specialised kernel runs a large batch about twice as fast, and costs a compile the first
        time an option set is met on a machine.
    **variants
        Per-variant values of LoopConfig fields, each a sequence of the same length n
        (``deadzone_fraction=np.linspace(0, 0.1, 50)``, ``seed=range(1000)``,
        ``params=[...]``, ``poles=[...]``, ``x0=array (n, 4)``). Fields not given are shared.

    Returns
    -------
    BatchResult
        Variants on the leading axis; each fallen variant frozen at its fall.

    Raises
    ------
    ValueError
        Empty batch, variants of different lengths, an unknown field, fields that must be
        shared (fidelity, model, friction, t_end_s, dt_s, compensator) differing, or ``spice``.

    Examples
    --------
    >>> b = simulate_batch(LoopConfig(t_end_s=4.0), deadzone_fraction=[0.01, 0.02])
    >>> b.x.shape[0], bool(b.amplitudes_deg()[1] > b.amplitudes_deg()[0])
    (2, True)
    """
    if specialise is not None and not isinstance(specialise, (bool, np.bool_)):
        raise ValueError(f"specialise must be True, False or None (from the batch's size), got {specialise!r}")
    if isinstance(configs, LoopConfig):
        base = configs
        if not variants:
            cfgs = [base]
        else:
            lengths = {}
            for k, v in variants.items():
                try:
                    lengths[k] = len(v)
                except TypeError:
                    raise ValueError(f"variant {k} must be a sequence (one value per variant), got {v!r}") from None
            if len(set(lengths.values())) != 1:
                raise ValueError(f"variants must have one length, got {lengths}")
            n = next(iter(lengths.values()))
            cfgs = LoopConfig.variants(base, variants, n)
    else:
        if variants:
            raise ValueError("give variants only with a single base LoopConfig")
        cfgs = list(configs)
        if not all(isinstance(c, LoopConfig) for c in cfgs):
            raise ValueError("configs must be LoopConfig objects")
    if not cfgs:
        raise ValueError("a batch needs at least one run")
    if cfgs[0].fidelity == "spice":
        raise ValueError("simulate_batch runs the ideal and measured fidelities; spice runs one at a time")
    if len(cfgs) == 1:
        r = _run(cfgs)
        e = len(r.t) - 1
        tr = (r.torque_nm[None], r.torque_net_nm[None], r.servo_v[None]) if traces else (None, None, None)
        return BatchResult(r.t, r.x[None], *tr, np.array([e]), [r.fell_reason], (cfgs[0],), r.dt_s)
    return _run(cfgs, traces=bool(traces), state_dtype=state_dtype, special=specialise)
