// Bulk building of answer objects: many records (dicts) from columns.
//
// The answers of a query are columnar (one numpy array per field); their JSON
// form is one dict per locus with nested lists of numbers.  Built from
// Python, every float, list and dict costs an interpreter round trip; built
// here it costs an allocation.  This is the one place where the extension
// creates Python objects in bulk, and it runs with the GIL held.
#include <Python.h>

#include <string>

#include "common.hpp"

#include <nanobind/stl/string.h>

namespace rangeloc {

namespace {

// One column: a numeric array (float64 or int64, C-contiguous, first axis the
// records), a sequence of ready objects (one per record), or one constant
// object shared by every record.
struct Column {
    enum Kind { F64, I64, OBJECTS, CONSTANT } kind = CONSTANT;
    const void* data = nullptr;
    std::vector<size_t> shape;  // per-record shape
    size_t stride = 1;          // elements per record
    nb::object obj;             // the sequence or the constant
};

// A nested list of the numbers at p with the given shape (from dimension d on).
template <typename T>
PyObject* nested(const T* p, const std::vector<size_t>& shape, size_t d, size_t& at) {
    if (d == shape.size()) {
        if constexpr (std::is_same_v<T, double>) return PyFloat_FromDouble(p[at++]);
        else return PyLong_FromLongLong(static_cast<long long>(p[at++]));
    }
    PyObject* list = PyList_New(static_cast<Py_ssize_t>(shape[d]));
    if (!list) return nullptr;
    for (size_t k = 0; k < shape[d]; ++k) {
        PyObject* item = nested(p, shape, d + 1, at);
        if (!item) {
            Py_DECREF(list);
            return nullptr;
        }
        PyList_SET_ITEM(list, static_cast<Py_ssize_t>(k), item);
    }
    // Lists of numbers hold no reference cycles: keeping the collector off
    // them spares every later collection a walk over a million containers.
    PyObject_GC_UnTrack(list);
    return list;
}

PyObject* value(const Column& c, size_t r) {
    switch (c.kind) {
        case Column::F64: {
            size_t at = 0;
            return nested(static_cast<const double*>(c.data) + r * c.stride, c.shape, 0, at);
        }
        case Column::I64: {
            size_t at = 0;
            return nested(static_cast<const int64_t*>(c.data) + r * c.stride, c.shape, 0, at);
        }
        case Column::OBJECTS: {
            PyObject* item = PySequence_GetItem(c.obj.ptr(), static_cast<Py_ssize_t>(r));
            return item;  // new reference
        }
        default:
            Py_INCREF(c.obj.ptr());
            return c.obj.ptr();
    }
}

}  // namespace

nb::list records(nb::list key_list, nb::list columns, size_t n) {
    if (nb::len(columns) != nb::len(key_list)) throw nb::value_error("records: one column per key");
    std::vector<std::string> keys;
    std::vector<nb::object> key_objs;
    for (nb::handle k : key_list) {
        key_objs.push_back(nb::borrow<nb::str>(k));
        keys.push_back(nb::cast<std::string>(k));
    }
    std::vector<Column> cols(keys.size());
    for (size_t k = 0; k < keys.size(); ++k) {
        nb::handle h = columns[k];
        Column& c = cols[k];
        if (nb::isinstance<nb::ndarray<>>(h)) {
            auto arr = nb::cast<nb::ndarray<nb::c_contig, nb::device::cpu>>(h);
            if (arr.ndim() < 1 || arr.shape(0) != n) throw nb::value_error(("records: column '" + keys[k] + "' has the wrong length").c_str());
            if (arr.dtype() == nb::dtype<double>()) c.kind = Column::F64;
            else if (arr.dtype() == nb::dtype<int64_t>()) c.kind = Column::I64;
            else throw nb::type_error(("records: column '" + keys[k] + "' must be float64 or int64").c_str());
            c.data = arr.data();
            c.stride = 1;
            for (size_t d = 1; d < arr.ndim(); ++d) {
                c.shape.push_back(arr.shape(d));
                c.stride *= arr.shape(d);
            }
            c.obj = nb::borrow(h);  // keeps the buffer alive
        } else if (nb::isinstance<nb::list>(h) || nb::isinstance<nb::tuple>(h)) {
            if (nb::len(h) != n) throw nb::value_error(("records: column '" + keys[k] + "' has the wrong length").c_str());
            c.kind = Column::OBJECTS;
            c.obj = nb::borrow(h);
        } else {
            c.kind = Column::CONSTANT;
            c.obj = nb::borrow(h);
        }
    }
    PyObject* out = PyList_New(static_cast<Py_ssize_t>(n));
    if (!out) throw nb::python_error();
    for (size_t r = 0; r < n; ++r) {
        // Presized: no rehash while the record's keys go in.
        PyObject* d = _PyDict_NewPresized(static_cast<Py_ssize_t>(cols.size()));
        if (!d) {
            Py_DECREF(out);
            throw nb::python_error();
        }
        PyList_SET_ITEM(out, static_cast<Py_ssize_t>(r), d);
        for (size_t k = 0; k < cols.size(); ++k) {
            PyObject* v = value(cols[k], r);
            if (!v || PyDict_SetItem(d, key_objs[k].ptr(), v) != 0) {
                Py_XDECREF(v);
                Py_DECREF(out);
                throw nb::python_error();
            }
            Py_DECREF(v);
        }
        // After the items, not before: inserting a container re-tracks a dict.  A new
        // record of numbers, lists and other records holds no cycle (see nested()).
        PyObject_GC_UnTrack(d);
    }
    return nb::steal<nb::list>(out);
}

void bind_records(nb::module_& m) {
    using namespace nb::literals;
    m.def("records", &records, "keys"_a, "columns"_a, "n"_a,
          "n dicts {key: value}: a numeric column (float64/int64 array, first axis the records) gives nested lists, "
          "a list or tuple one object per record, anything else the same object in every record.");
}

}  // namespace rangeloc
