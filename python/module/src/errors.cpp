#include "errors.h"

#include "forcefield/error.h"

namespace py = pybind11;

namespace forcefield::python {
namespace {

// Owned by the module object for the life of the interpreter (added with add_object).
PyObject* g_error = nullptr;
PyObject* g_invalid_argument = nullptr;
PyObject* g_device_limit = nullptr;
PyObject* g_no_device = nullptr;
PyObject* g_dataset = nullptr;
PyObject* g_io = nullptr;

PyObject* make_exception(py::module_& m, const char* name, PyObject* base, PyObject* second_base, const char* doc) {
  const std::string qualified = std::string("forcefield.") + name;
  PyObject* bases = second_base ? PyTuple_Pack(2, base, second_base) : PyTuple_Pack(1, base);
  PyObject* type = PyErr_NewExceptionWithDoc(qualified.c_str(), doc, bases, nullptr);
  Py_DECREF(bases);
  if (!type) throw py::error_already_set();
  m.add_object(name, py::handle(type));  // the module keeps a reference
  Py_DECREF(type);
  return type;
}

PyObject* type_for(ErrorCode code) {
  switch (code) {
    case ErrorCode::kInvalidArgument:
    case ErrorCode::kInvalidIntrinsics:
    case ErrorCode::kInvalidPose:
    case ErrorCode::kImageSizeMismatch:
    case ErrorCode::kUnknownMergeScheme: return g_invalid_argument;
    case ErrorCode::kDeviceLimit: return g_device_limit;
    case ErrorCode::kNoSuitableDevice: return g_no_device;
    case ErrorCode::kDataset: return g_dataset;
    case ErrorCode::kIo: return g_io;
    case ErrorCode::kVulkan:
    case ErrorCode::kTimeout: return g_error;
  }
  return g_error;
}

void raise(const Error& e) {
  PyObject* type = type_for(e.code());
  py::object instance = py::reinterpret_borrow<py::object>(type)(py::str(e.what()));
  instance.attr("code") = py::str(to_string(e.code()));
  if (e.code() == ErrorCode::kVulkan) instance.attr("vk_result") = py::int_(e.vk_result());
  if (e.code() == ErrorCode::kDeviceLimit) {
    const auto& limit = e.device_limit();
    instance.attr("limit") = limit ? py::object(py::str(limit->limit)) : py::none();
    instance.attr("limit_value") = limit ? py::object(py::int_(limit->limit_value)) : py::none();
    instance.attr("requested") = limit ? py::object(py::int_(limit->requested)) : py::none();
    instance.attr("unit") = limit ? py::object(py::str(limit->unit)) : py::none();
  }
  PyErr_SetObject(type, instance.ptr());
}

}  // namespace

void register_errors(py::module_& m) {
  g_error = make_exception(m, "Error", PyExc_RuntimeError, nullptr,
                           "Every error of the forcefield engine. `code` names its category (as forcefield's C++ "
                           "ErrorCode prints it, e.g. 'vulkan error', 'timeout').");
  g_invalid_argument = make_exception(m, "InvalidArgumentError", g_error, PyExc_ValueError,
                                      "A parameter out of its domain; the message starts with the parameter's name.");
  g_device_limit = make_exception(
      m, "DeviceLimitError", g_error, nullptr,
      "A resource larger than the device allows, refused before anything was allocated. Attributes: limit (its name, "
      "e.g. 'maxStorageBufferRange'), limit_value and requested (in `unit`: 'bytes', 'voxels', 'pixels', 'slabs'); "
      "None where the engine did not give them.");
  g_no_device = make_exception(m, "NoSuitableDeviceError", g_error, nullptr,
                               "No Vulkan device passes the requirements; the message lists every candidate and why.");
  g_dataset = make_exception(m, "DatasetError", g_error, PyExc_ValueError,
                             "A dataset or volume folder that is missing or malformed (names the file and line).");
  g_io = make_exception(m, "IoError", g_error, PyExc_OSError, "A file or folder that could not be read or written.");
  py::register_exception_translator([](std::exception_ptr p) {
    try {
      if (p) std::rethrow_exception(p);
    } catch (const Error& e) {
      raise(e);
    }
  });
}

}  // namespace forcefield::python
