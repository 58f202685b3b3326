"""`moglow experiment`: the paper's objective study (systems as data, trained, sampled and
evaluated), above training and evaluation."""

from moglow.experiment.run import run_experiment
from moglow.experiment.systems import FULL_BODY, UPPER_BODY, System, select_systems

__all__ = ["FULL_BODY", "UPPER_BODY", "System", "run_experiment", "select_systems"]
