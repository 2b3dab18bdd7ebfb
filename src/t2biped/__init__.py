"""t2biped: Wang et al. (2013) type-2 fuzzy trunk control with SRUKF state
estimation for a 7-link sagittal biped, rebuilt on Pinocchio."""

__version__ = "0.1.0"
