// Python's and numpy's scalar rules the compiled core follows, so that it decides as the Python
// reference does where the rules differ from C++'s: min / max (which argument a NaN comparison
// returns), numpy.sign (of 0 and NaN), numpy.maximum (NaN) and numpy's float remainder (its sign).
#pragma once

#include <cmath>

namespace atrias_core
{
  // Python's min(a, b) and max(a, b): the first argument unless the second compares smaller
  // (larger), so that a NaN passes through as in Python
  inline double py_min(double a, double b)
  {
    return b < a ? b : a;
  }
  inline double py_max(double a, double b)
  {
    return b > a ? b : a;
  }
  // numpy.maximum(a, b): NaN if either is NaN
  inline double np_maximum(double a, double b)
  {
    if (std::isnan(a) || std::isnan(b))
      return std::isnan(a) ? a : b;
    return a >= b ? a : b;
  }
  // numpy.sign
  inline double np_sign(double x)
  {
    return x > 0.0 ? 1.0 : (x < 0.0 ? -1.0 : (x == 0.0 ? 0.0 : x));
  }
  // numpy.mod for floats (npy_divmod's remainder: the sign of the divisor)
  inline double np_mod(double a, double b)
  {
    double m = std::fmod(a, b);
    if (m != 0.0)
    {
      if ((b < 0) != (m < 0))
        m += b;
    }
    else
      m = std::copysign(0.0, b);
    return m;
  }
} // namespace atrias_core
