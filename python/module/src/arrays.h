#pragma once
// Checking and converting what Python hands the module: NumPy arrays of a stated dtype, shape and
// memory order, and small numeric arguments (vectors, matrices). Every failure raises TypeError
// (wrong kind of data) or forcefield.InvalidArgumentError, a ValueError (wrong shape, order or
// value), naming the parameter and the form expected. Nothing is converted in a way that could
// change its meaning: integers and floats widen to float64 for geometry (exact for every value a
// pose or a point can hold), but a depth image must already be float32 metres or uint16 raw, and
// complex, boolean or object arrays are refused. Thread safety: call with the GIL held.
#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>

#include "forcefield/error.h"

namespace forcefield::python {

namespace py = pybind11;

/// forcefield.InvalidArgumentError (a ValueError) with "<param>: <message>".
[[noreturn]] inline void invalid(const std::string& param, const std::string& message) {
  throw Error(ErrorCode::kInvalidArgument, param + ": " + message);
}

/// "(480, 640)" for an array's shape.
inline std::string shape_text(const py::array& a) {
  std::string out = "(";
  for (py::ssize_t i = 0; i < a.ndim(); ++i) out += (i ? ", " : "") + std::to_string(a.shape(i));
  return out + (a.ndim() == 1 ? ",)" : ")");
}

inline std::string dtype_text(const py::array& a) { return py::str(a.dtype()).cast<std::string>(); }

/// `obj` as a C-order float64 array, from any array-like of integers or reals (a list, a tuple,
/// an ndarray of any real dtype): TypeError for anything else (strings, objects, complex, bool).
/// numpy.asarray(obj), or TypeError naming the parameter when NumPy cannot make an array of it.
inline py::array as_ndarray(const py::handle& obj, const std::string& param, const std::string& expected) {
  try {
    return py::module_::import("numpy").attr("asarray")(obj);
  } catch (const py::error_already_set&) {
    throw py::type_error(param + ": expected " + expected);
  }
}

inline py::array_t<double> as_real_array(const py::handle& obj, const std::string& param, const std::string& expected) {
  const py::array a = as_ndarray(obj, param, expected);
  const char kind = a.dtype().kind();
  if (kind != 'f' && kind != 'i' && kind != 'u') {
    throw py::type_error(param + ": expected " + expected + " of real numbers, got dtype " + dtype_text(a));
  }
  return py::array_t<double, py::array::c_style | py::array::forcecast>::ensure(a);
}

/// A real (rows × cols) matrix; ValueError naming the shape otherwise, or a non-finite entry.
template <int Rows, int Cols>
Eigen::Matrix<double, Rows, Cols> as_matrix(const py::handle& obj, const std::string& param,
                                            const std::string& expected) {
  const py::array_t<double> a = as_real_array(obj, param, expected);
  if (a.ndim() != 2 || a.shape(0) != Rows || a.shape(1) != Cols) {
    invalid(param, "expected " + expected + ", got shape " + shape_text(a));
  }
  Eigen::Matrix<double, Rows, Cols> m;
  for (int r = 0; r < Rows; ++r) {
    for (int c = 0; c < Cols; ++c) m(r, c) = a.at(r, c);
  }
  if (!m.allFinite()) invalid(param, "every entry must be finite");
  return m;
}

/// A real vector of N entries (a tuple, a list or a 1-D array).
template <int N>
Eigen::Matrix<double, N, 1> as_vector(const py::handle& obj, const std::string& param, const std::string& expected) {
  const py::array_t<double> a = as_real_array(obj, param, expected);
  if (a.ndim() != 1 || a.shape(0) != N) invalid(param, "expected " + expected + ", got shape " + shape_text(a));
  Eigen::Matrix<double, N, 1> v;
  for (int i = 0; i < N; ++i) v(i) = a.at(i);
  if (!v.allFinite()) invalid(param, "every entry must be finite");
  return v;
}

/// Three non-negative (origin) or positive (dims) voxel counts; an int n means (n, n, n) when
/// `allow_scalar`.
inline std::array<int64_t, 3> as_index3(const py::handle& obj, const std::string& param, bool allow_scalar,
                                        int64_t minimum) {
  std::array<int64_t, 3> out{};
  const std::string expected =
      allow_scalar ? "an int or 3 ints (voxels along x, y, z)" : "3 ints (voxels along x, y, z)";
  if (allow_scalar && py::isinstance<py::int_>(obj) && !py::isinstance<py::bool_>(obj)) {
    out.fill(obj.cast<int64_t>());
  } else {
    const py::array a = as_ndarray(obj, param, expected);
    const char kind = a.dtype().kind();
    if (kind != 'i' && kind != 'u')
      throw py::type_error(param + ": expected " + expected + ", got dtype " + dtype_text(a));
    if (a.ndim() != 1 || a.shape(0) != 3) invalid(param, "expected " + expected + ", got shape " + shape_text(a));
    const auto v = py::array_t<int64_t, py::array::c_style | py::array::forcecast>::ensure(a);
    for (int i = 0; i < 3; ++i) out[static_cast<size_t>(i)] = v.at(i);
  }
  for (int64_t v : out) {
    if (v < minimum) {
      invalid(param, "every entry must be >= " + std::to_string(minimum) + ", got (" + std::to_string(out[0]) + ", " +
                         std::to_string(out[1]) + ", " + std::to_string(out[2]) + ")");
    }
  }
  return out;
}

/// An ndarray (not a list: a copy would hide what the caller's data is) of exactly `dtype`,
/// `ndim` dimensions and C order (row-major, contiguous).
inline py::array require_array(const py::handle& obj, const std::string& param, const std::string& expected,
                               const std::vector<py::dtype>& dtypes, py::ssize_t ndim) {
  if (!py::isinstance<py::array>(obj)) {
    throw py::type_error(param + ": expected " + expected + " (a numpy.ndarray), got " +
                         py::str(py::type::of(obj).attr("__name__")).cast<std::string>());
  }
  py::array a = py::reinterpret_borrow<py::array>(obj);
  bool dtype_ok = false;
  for (const py::dtype& d : dtypes) dtype_ok = dtype_ok || a.dtype().equal(d);
  if (!dtype_ok) throw py::type_error(param + ": expected " + expected + ", got dtype " + dtype_text(a));
  if (a.ndim() != ndim) invalid(param, "expected " + expected + ", got shape " + shape_text(a));
  if (!(a.flags() & py::array::c_style)) {
    invalid(param, "expected " + expected +
                       " in C order (row-major, contiguous); got a strided or Fortran-order array: pass "
                       "numpy.ascontiguousarray(" +
                       param + ")");
  }
  return a;
}

}  // namespace forcefield::python
