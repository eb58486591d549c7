#pragma once
// forcefield's exceptions in Python and the translation of forcefield::Error into them.
//
//   forcefield.Error(RuntimeError)                     every error of the engine; .code names the category
//   forcefield.InvalidArgumentError(Error, ValueError) a parameter out of its domain (names the parameter)
//   forcefield.DeviceLimitError(Error)                 a resource larger than the device allows:
//                                                      .limit, .limit_value, .requested, .unit
//   forcefield.NoSuitableDeviceError(Error)            no Vulkan device passes the requirements
//   forcefield.DatasetError(Error, ValueError)         a dataset or volume folder that is missing or malformed
//   forcefield.IoError(Error, OSError)                 a file that could not be read or written
//
// Arrays of the wrong dtype raise TypeError, of the wrong shape or memory order ValueError; both
// name the expected form (arrays.h). Thread safety: register() runs once at import; the
// translator runs with the GIL held, like every pybind11 translator.
#include <string>

#include <pybind11/pybind11.h>

namespace forcefield::python {

/// Creates the exception classes in `m` and registers the translator of forcefield::Error.
void register_errors(pybind11::module_& m);

}  // namespace forcefield::python
