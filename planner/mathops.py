"""Elementary functions that work alike on floats, numpy arrays and CasADi symbols.

The chapter-2 physics is written once and evaluated three ways: on Python floats
(worked examples), on numpy arrays (re-simulation, plots) and on CasADi ``SX``/``MX``
expressions (the optimiser).  Each function here dispatches on the *type* of its
argument only, never on its value, so an expression graph built from the physics is the
same function that the numeric code evaluates.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

_CASADI_TYPES = (ca.SX, ca.MX, ca.DM)


def is_symbolic(*values) -> bool:
    """True when any argument is a CasADi SX, MX or DM value."""
    return any(isinstance(v, _CASADI_TYPES) for v in values)


def _unary(numpy_function, casadi_function):
    def apply(x):
        if isinstance(x, _CASADI_TYPES):
            return casadi_function(x)
        return numpy_function(x)

    apply.__name__ = numpy_function.__name__
    apply.__doc__ = f"``{numpy_function.__name__}`` for floats, arrays and CasADi values."
    return apply


sin = _unary(np.sin, ca.sin)
cos = _unary(np.cos, ca.cos)
tan = _unary(np.tan, ca.tan)
arctan = _unary(np.arctan, ca.atan)
arcsin = _unary(np.arcsin, ca.asin)
sqrt = _unary(np.sqrt, ca.sqrt)
exp = _unary(np.exp, ca.exp)
fabs = _unary(np.abs, ca.fabs)


def arctan2(y, x):
    """Four-quadrant arctangent of ``y / x`` [rad] for floats, arrays and CasADi values."""
    if is_symbolic(y, x):
        return ca.atan2(y, x)
    return np.arctan2(y, x)


def smooth_abs(x, width):
    """``sqrt(x^2 + width^2)``: a differentiable stand-in for ``|x|``.

    Its error against ``|x|`` is at most ``width`` (at ``x = 0``) and falls as
    ``width^2 / (2 |x|)`` away from zero.
    """
    return sqrt(x * x + width * width)
