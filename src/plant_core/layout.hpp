// Named data across the C++/Python boundary: each flat output of a compiled kernel is described
// by one table of fields (name, offset, rows, cols), defined once next to the code that writes it
// and bound as the kernel's ``layout``; the Python side takes its views by name from that table.
#pragma once

namespace atrias_core
{
  struct Field
  {
    const char * name;
    int offset;
    int rows; // numbers = rows * cols; cols 0: a vector of rows, rows 1 and cols 0: a scalar
    int cols;
    int size() const { return cols > 0 ? rows * cols : rows; }
  };
} // namespace atrias_core
