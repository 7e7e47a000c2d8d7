"""Studies on top of the loop: describing functions, parameter sweeps (Figure 6-2 as a curve) and
the Monte Carlo over part tolerances."""
from pendulab.cosim.studies.describing import (DFPrediction, deadzone_df, predict_for_config, predict_limit_cycle,
                                               saturation_df)
from pendulab.cosim.studies.sweeps import StudyResult, damping_study, deadzone_study
from pendulab.cosim.studies.montecarlo import MonteCarloResult, run_montecarlo

__all__ = ["DFPrediction", "deadzone_df", "predict_for_config", "predict_limit_cycle", "saturation_df",
           "StudyResult", "damping_study", "deadzone_study", "MonteCarloResult", "run_montecarlo"]
