from engine.operators.base import OPERATOR_REGISTRY, LinearOperator, register_operator
from engine.operators.coded_exposure import CodedExposure

__all__ = ["OPERATOR_REGISTRY", "CodedExposure", "LinearOperator", "register_operator"]
