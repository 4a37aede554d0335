"""Stiffness estimators: one module per estimator, all following the protocol in ``base``."""

from stiffcli.estimators.base import Estimator, EstimatorTrace
from stiffcli.estimators.coba import Coba, CobaParams, fob_eigenvalues
from stiffcli.estimators.rls import Rls, RlsJoint, RlsParams

__all__ = ["Coba", "CobaParams", "Estimator", "EstimatorTrace", "fob_eigenvalues", "Rls", "RlsJoint", "RlsParams"]
