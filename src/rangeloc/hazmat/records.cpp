// Bulk building of answer objects and of their JSON text, from columns.
//
// The answers of a query are columnar (one numpy array per field); their JSON
// form is one record (dict) per locus with nested lists of numbers.  Built
// from Python, every float, list and dict costs an interpreter round trip;
// built here it costs an allocation.  Written straight to JSON text it costs
// no Python object at all: a record's numbers go from the arrays to the bytes.
//
// A `Records` object describes n records by columns, without building them:
// `build()` makes the dicts, `dumps()` writes any JSON-able Python value (a
// document holding `Records` and `JsonChain` objects among dicts, lists,
// strings and numbers) as the bytes `json.dumps` would give with the same
// separators (floats as Python's repr, shortest round trip; ensure_ascii).
// This is the one place where the extension touches Python objects in bulk,
// and it runs with the GIL held.
#include <Python.h>

#include <charconv>
#include <cstdlib>
#include <cstring>
#include <exception>
#include <new>
#include <string>
#include <thread>
#include <unordered_map>
#include <utility>

#include "common.hpp"

#include <nanobind/stl/string.h>

namespace rangeloc {

namespace {

struct Spec;

// One column: a numeric array (float64 or int64, C-contiguous, first axis the
// records), a sequence of ready objects (one per record), nested records (one
// per record), or one constant object shared by every record.
struct Column {
    enum Kind { F64, I64, OBJECTS, RECORDS, CONSTANT } kind = CONSTANT;
    const void* data = nullptr;
    std::vector<size_t> shape;  // per-record shape
    size_t stride = 1;          // elements per record
    nb::object obj;             // the array (kept alive), the sequence, the nested Records or the constant
    const Spec* sub = nullptr;  // RECORDS: the nested description (owned by obj)
};

// n records: their keys (as Python strings and as JSON text) and columns.
struct Spec {
    size_t n = 0;
    std::vector<nb::object> keys;
    std::vector<std::string> key_json;  // "key" quoted and escaped
    std::vector<Column> cols;
};

}  // namespace

// The Python-visible description of n records (rangeloc.hazmat._core.Records).
struct Records {
    Spec spec;
};

// Several parts (Records or sequences of JSON-able objects) written as one
// JSON array (rangeloc.hazmat._core.JsonChain).
struct JsonChain {
    std::vector<nb::object> parts;
};

namespace {

// ----------------------------------------------------------------------
// JSON text of scalars

// A growing text buffer: appends check the room once, not per character (half
// a megabyte a thousand loci, mostly numbers of a dozen characters).  Plain
// malloc/realloc, not std::string: growing never zero-fills, and a large
// buffer grows by remapping its pages rather than copying them.
class Text {
    char* buf_ = nullptr;  // [0, n_) the text, [n_, cap_) room
    size_t n_ = 0, cap_ = 0;

    void grow(size_t need) {
        size_t cap = std::max(2 * cap_, need + 4096);
        char* b = static_cast<char*>(std::realloc(buf_, cap));
        if (!b) throw std::bad_alloc();
        buf_ = b;
        cap_ = cap;
    }

  public:
    Text() = default;
    Text(const Text&) = delete;
    Text& operator=(const Text&) = delete;
    Text(Text&& o) noexcept : buf_(o.buf_), n_(o.n_), cap_(o.cap_) { o.buf_ = nullptr, o.n_ = o.cap_ = 0; }
    Text& operator=(Text&& o) noexcept {
        std::swap(buf_, o.buf_);
        std::swap(n_, o.n_);
        std::swap(cap_, o.cap_);
        return *this;
    }
    ~Text() { std::free(buf_); }

    // Room for k more characters, written from the returned pointer on (then commit()).
    char* room(size_t k) {
        if (n_ + k > cap_) grow(n_ + k);
        return buf_ + n_;
    }
    void commit(const char* end) { n_ = static_cast<size_t>(end - buf_); }
    void append(const char* p, size_t k) {
        std::memcpy(room(k), p, k);
        n_ += k;
    }
    void append(size_t k, char c) {
        std::memset(room(k), c, k);
        n_ += k;
    }
    Text& operator+=(char c) {
        *room(1) = c;
        ++n_;
        return *this;
    }
    Text& operator+=(const char* z) {
        append(z, std::strlen(z));
        return *this;
    }
    Text& operator+=(const std::string& z) {
        append(z.data(), z.size());
        return *this;
    }
    size_t size() const { return n_; }
    void resize(size_t k) { n_ = k; }  // truncates only
    const char* data() const { return buf_; }
    std::string str() const { return std::string(buf_ ? buf_ : "", n_); }
};

// A string as JSON text, as json.dumps with ensure_ascii=True: the short
// escapes, \u00XX for other control characters, \uXXXX (lower-case hex,
// surrogate pairs above U+FFFF) for DEL and everything outside ASCII.
void write_string(Text& out, PyObject* s) {
    static const char HEX[] = "0123456789abcdef";
    Py_ssize_t n = PyUnicode_GET_LENGTH(s);
    int kind = PyUnicode_KIND(s);
    const void* data = PyUnicode_DATA(s);
    out += '"';
    auto u4 = [&](unsigned c) {
        out += "\\u";
        out += HEX[(c >> 12) & 15];
        out += HEX[(c >> 8) & 15];
        out += HEX[(c >> 4) & 15];
        out += HEX[c & 15];
    };
    for (Py_ssize_t i = 0; i < n; ++i) {
        Py_UCS4 c = PyUnicode_READ(kind, data, i);
        switch (c) {
            case '"': out += "\\\""; break;
            case '\\': out += "\\\\"; break;
            case '\n': out += "\\n"; break;
            case '\r': out += "\\r"; break;
            case '\t': out += "\\t"; break;
            case '\b': out += "\\b"; break;
            case '\f': out += "\\f"; break;
            default:
                if (c < 0x20) u4(c);
                else if (c < 0x7f) out += static_cast<char>(c);  // DEL and above escaped, as json.dumps does
                else if (c <= 0xffff) u4(c);
                else {
                    unsigned v = c - 0x10000;
                    u4(0xd800 | (v >> 10));
                    u4(0xdc00 | (v & 0x3ff));
                }
        }
    }
    out += '"';
}

// A double as Python's repr writes it (float_repr_style 'short'): the
// shortest digits that round-trip (std::to_chars gives the same digits as
// Python's dtoa mode 0), in positional notation when the decimal exponent e
// of the first digit is in [-4, 16), else as d.ddde+XX (two exponent digits
// at least); integral values keep ".0".  Non-finite values as json.dumps
// writes them (NaN, Infinity, -Infinity).
void write_double(Text& out, double x) {
    if (std::isnan(x)) {
        out += "NaN";
        return;
    }
    if (std::isinf(x)) {
        out += x > 0 ? "Infinity" : "-Infinity";
        return;
    }
    char sci[32];
    const char* end = std::to_chars(sci, sci + sizeof sci, x, std::chars_format::scientific).ptr;
    const char* p = sci;
    // At most 17 digits, a sign, "0." and 4 zeros, or an exponent of 3 digits: 32 characters.
    char* w = out.room(32);
    if (*p == '-') {
        *w++ = '-';
        ++p;
    }
    // p: d[.ddd]e(+|-)XX[X] -- the exponent has two digits or three, as in Python's repr.
    const char* sign = end[-3] == '+' || end[-3] == '-' ? end - 3 : end - 4;
    const char* rest = p + 2;                        // the digits after the first
    int nr = static_cast<int>(sign - 1 - p) - 2;     // how many (-1 without a point: none)
    if (nr < 0) nr = 0;
    int e = 0;
    for (const char* q = sign + 1; q < end; ++q) e = 10 * e + (*q - '0');
    if (*sign == '-') e = -e;
    if (e < -4 || e >= 16) {
        // The exponent form: to_chars's text as it is.
        std::memcpy(w, p, static_cast<size_t>(end - p));
        w += end - p;
    } else if (e >= 0) {
        // e + 1 digits before the point.
        *w++ = *p;
        if (nr <= e) {
            std::memcpy(w, rest, nr);
            w += nr;
            std::memset(w, '0', e - nr);
            w += e - nr;
            *w++ = '.';
            *w++ = '0';
        } else {
            std::memcpy(w, rest, e);
            w += e;
            *w++ = '.';
            std::memcpy(w, rest + e, nr - e);
            w += nr - e;
        }
    } else {
        *w++ = '0';
        *w++ = '.';
        std::memset(w, '0', -e - 1);
        w += -e - 1;
        *w++ = *p;
        std::memcpy(w, rest, nr);
        w += nr;
    }
    out.commit(w);
}

void write_int(Text& out, long long v) {
    char* w = out.room(24);
    out.commit(std::to_chars(w, w + 24, v).ptr);
}

// ----------------------------------------------------------------------
// Python objects of the records

PyObject* build_record(const Spec& s, size_t r);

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
        case Column::OBJECTS:
            return PySequence_GetItem(c.obj.ptr(), static_cast<Py_ssize_t>(r));  // new reference
        case Column::RECORDS:
            return build_record(*c.sub, r);
        default:
            Py_INCREF(c.obj.ptr());
            return c.obj.ptr();
    }
}

// Record r of s as a new dict (nullptr with the Python error set on failure).
PyObject* build_record(const Spec& s, size_t r) {
    // Presized: no rehash while the record's keys go in.
    PyObject* d = _PyDict_NewPresized(static_cast<Py_ssize_t>(s.cols.size()));
    if (!d) return nullptr;
    for (size_t k = 0; k < s.cols.size(); ++k) {
        PyObject* v = value(s.cols[k], r);
        if (!v || PyDict_SetItem(d, s.keys[k].ptr(), v) != 0) {
            Py_XDECREF(v);
            Py_DECREF(d);
            return nullptr;
        }
        Py_DECREF(v);
    }
    // After the items, not before: inserting a container re-tracks a dict.  A new
    // record of numbers, lists and other records holds no cycle (see nested()).
    PyObject_GC_UnTrack(d);
    return d;
}

// ----------------------------------------------------------------------
// JSON text

// json.dumps's layout: with indent >= 0 every array and object opens a new
// line per item, indented by `indent` spaces a level, items separated by ","
// and keys by ": "; with indent < 0 compact (",", ":").
// Whether records of s can be written without the interpreter (numbers,
// nested records and constants, whose text is made beforehand).
bool pure(const Spec& s) {
    for (const Column& c : s.cols) {
        if (c.kind == Column::OBJECTS) return false;
        if (c.kind == Column::RECORDS && !pure(*c.sub)) return false;
    }
    return true;
}

using ConstantTexts = std::unordered_map<const Column*, std::string>;

struct Writer {
    Text out;
    // Text written before `out`, in order: the runs of records written on
    // other threads go here as they are (see parallel_records), not copied
    // into `out`; bytes() joins everything once.
    std::vector<Text> done;
    int indent = -1;
    int threads = 1;
    // While writing without the GIL: the text of every constant column.
    const ConstantTexts* constants = nullptr;

    void newline(int level) {
        if (indent < 0) return;
        out += '\n';
        out.append(static_cast<size_t>(indent) * static_cast<size_t>(level), ' ');
    }
    void item(bool first, int level) {
        if (!first) out += ',';
        newline(level);
    }
    void key(const std::string& quoted) {
        out += quoted;
        out += indent < 0 ? ":" : ": ";
    }

    template <typename T>
    void numbers(const T* p, const std::vector<size_t>& shape, size_t d, size_t& at, int level) {
        if (d == shape.size()) {
            if constexpr (std::is_same_v<T, double>) write_double(out, p[at++]);
            else write_int(out, static_cast<long long>(p[at++]));
            return;
        }
        if (shape[d] == 0) {
            out += "[]";
            return;
        }
        out += '[';
        for (size_t k = 0; k < shape[d]; ++k) {
            item(k == 0, level + 1);
            numbers(p, shape, d + 1, at, level + 1);
        }
        newline(level);
        out += ']';
    }

    void column(const Column& c, size_t r, int level) {
        switch (c.kind) {
            case Column::F64: {
                size_t at = 0;
                numbers(static_cast<const double*>(c.data) + r * c.stride, c.shape, 0, at, level);
                break;
            }
            case Column::I64: {
                size_t at = 0;
                numbers(static_cast<const int64_t*>(c.data) + r * c.stride, c.shape, 0, at, level);
                break;
            }
            case Column::OBJECTS: {
                nb::object obj = nb::steal(PySequence_GetItem(c.obj.ptr(), static_cast<Py_ssize_t>(r)));
                if (!obj) throw nb::python_error();
                value(obj.ptr(), level);
                break;
            }
            case Column::RECORDS:
                record(*c.sub, r, level);
                break;
            default:
                if (constants) out += constants->at(&c);
                else value(c.obj.ptr(), level);
        }
    }

    // The text of the constant columns of records of s written at `level`.
    void constant_texts(const Spec& s, int level, ConstantTexts& texts) const {
        for (const Column& c : s.cols) {
            if (c.kind == Column::RECORDS) constant_texts(*c.sub, level + 1, texts);
            else if (c.kind == Column::CONSTANT) {
                Writer w;
                w.indent = indent;
                w.value(c.obj.ptr(), level + 1);
                texts[&c] = w.out.str();
            }
        }
    }

    // Records [0, n) of s as items of an open array, on up to `threads`
    // threads without the GIL, each writing a contiguous run of records
    // (thousands of loci: a thread costs far less than its share).  The
    // calling thread writes the first run on to `out`; the others' runs follow
    // it in `done`, uncopied.
    bool parallel_records(const Spec& s, bool& first, int level) {
        int t = std::min<int>(threads, static_cast<int>(s.n / 1024));
        if (t < 2 || !pure(s)) return false;
        ConstantTexts texts;
        constant_texts(s, level + 1, texts);
        // A writer per run, each of its own (neighbours in one cache line would
        // bounce it between the cores at every character).
        std::vector<Writer> parts(t);
        std::vector<std::exception_ptr> errors(t);
        parts[0].out = std::move(out);
        auto run = [&](int k) {
            try {
                Writer& w = parts[k];
                w.indent = indent;
                w.constants = &texts;
                size_t lo = s.n * k / t, hi = s.n * (k + 1) / t;
                w.out.room((hi - lo) * 512);  // about a locus's text; more grows the buffer
                for (size_t r = lo; r < hi; ++r) {
                    w.item(first && r == 0, level + 1);
                    w.record(s, r, level + 1);
                }
            } catch (...) {
                errors[k] = std::current_exception();
            }
        };
        {
            nb::gil_scoped_release unlocked;
            std::vector<std::thread> pool;
            for (int k = 1; k < t; ++k) pool.emplace_back(run, k);
            run(0);
            for (auto& th : pool) th.join();
        }
        out = std::move(parts[0].out);
        for (auto& e : errors)
            if (e) std::rethrow_exception(e);
        for (int k = 1; k < t; ++k) {
            done.push_back(std::move(out));
            out = std::move(parts[k].out);
        }
        first = false;
        return true;
    }

    // Everything written, as one bytes object (one copy of the text).
    nb::bytes bytes() const {
        size_t total = out.size();
        for (const Text& d : done) total += d.size();
        PyObject* b = PyBytes_FromStringAndSize(nullptr, static_cast<Py_ssize_t>(total));
        if (!b) throw nb::python_error();
        char* w = PyBytes_AS_STRING(b);
        for (const Text& d : done) {
            std::memcpy(w, d.data(), d.size());
            w += d.size();
        }
        if (out.size()) std::memcpy(w, out.data(), out.size());
        return nb::steal<nb::bytes>(b);
    }

    void record(const Spec& s, size_t r, int level) {
        if (s.cols.empty()) {
            out += "{}";
            return;
        }
        out += '{';
        for (size_t k = 0; k < s.cols.size(); ++k) {
            item(k == 0, level + 1);
            key(s.key_json[k]);
            column(s.cols[k], r, level + 1);
        }
        newline(level);
        out += '}';
    }

    // The elements of a sequence, a Records or a JsonChain, as items of an open array.
    void elements(nb::handle h, bool& first, int level) {
        if (nb::isinstance<Records>(h)) {
            const Spec& s = nb::cast<const Records&>(h).spec;
            if (parallel_records(s, first, level)) return;
            for (size_t r = 0; r < s.n; ++r) {
                item(first, level + 1);
                first = false;
                record(s, r, level + 1);
            }
        } else if (nb::isinstance<JsonChain>(h)) {
            for (const nb::object& part : nb::cast<const JsonChain&>(h).parts) elements(part, first, level);
        } else {
            PyObject* seq = PySequence_Fast(h.ptr(), "dumps: a JsonChain part must be a sequence or Records");
            if (!seq) throw nb::python_error();
            nb::object keep = nb::steal(seq);
            Py_ssize_t n = PySequence_Fast_GET_SIZE(seq);
            PyObject** items = PySequence_Fast_ITEMS(seq);
            for (Py_ssize_t k = 0; k < n; ++k) {
                item(first, level + 1);
                first = false;
                value(items[k], level + 1);
            }
        }
    }

    void array(nb::handle h, int level) {
        bool first = true;
        size_t mark = out.size();
        out += '[';
        elements(h, first, level);
        if (first) {
            out.resize(mark);
            out += "[]";
            return;
        }
        newline(level);
        out += ']';
    }

    void value(PyObject* o, int level) {
        if (o == Py_None) out += "null";
        else if (o == Py_True) out += "true";
        else if (o == Py_False) out += "false";
        else if (PyUnicode_Check(o)) write_string(out, o);
        else if (PyFloat_Check(o)) write_double(out, PyFloat_AS_DOUBLE(o));
        else if (PyLong_Check(o)) {
            int overflow = 0;
            long long v = PyLong_AsLongLongAndOverflow(o, &overflow);
            if (overflow) {
                nb::object s = nb::steal(PyObject_Str(o));
                if (!s) throw nb::python_error();
                out += nb::cast<std::string>(s);
            } else {
                if (v == -1 && PyErr_Occurred()) throw nb::python_error();
                write_int(out, v);
            }
        } else if (PyDict_Check(o)) {
            if (PyDict_GET_SIZE(o) == 0) {
                out += "{}";
                return;
            }
            out += '{';
            Py_ssize_t pos = 0;
            PyObject *k, *v;
            bool first = true;
            while (PyDict_Next(o, &pos, &k, &v)) {
                if (!PyUnicode_Check(k)) throw nb::type_error("dumps: dict keys must be str");
                item(first, level + 1);
                first = false;
                write_string(out, k);
                out += indent < 0 ? ":" : ": ";
                value(v, level + 1);
            }
            newline(level);
            out += '}';
        } else if (PyList_Check(o) || PyTuple_Check(o) || nb::isinstance<Records>(o) || nb::isinstance<JsonChain>(o)) {
            array(o, level);
        } else if (PyObject_HasAttrString(o, "tolist")) {
            // numpy arrays and scalars: their Python values.
            nb::object plain = nb::steal(PyObject_CallMethod(o, "tolist", nullptr));
            if (!plain) throw nb::python_error();
            value(plain.ptr(), level);
        } else {
            nb::object tn = nb::steal(PyObject_Str(reinterpret_cast<PyObject*>(Py_TYPE(o))));
            throw nb::type_error(("dumps: object of type " + nb::cast<std::string>(tn) + " is not JSON serializable").c_str());
        }
    }
};

// ----------------------------------------------------------------------
// parsing a description

void parse(Spec& s, size_t n, nb::dict columns) {
    s.n = n;
    for (auto [k, h] : columns) {
        if (!nb::isinstance<nb::str>(k)) throw nb::type_error("Records: keys must be str");
        std::string name = nb::cast<std::string>(k);
        s.keys.push_back(nb::borrow(k));
        Text quoted;
        write_string(quoted, k.ptr());
        s.key_json.push_back(quoted.str());
        Column c;
        if (nb::isinstance<nb::ndarray<>>(h)) {
            auto arr = nb::cast<nb::ndarray<nb::c_contig, nb::device::cpu>>(h);
            if (arr.ndim() < 1 || arr.shape(0) != n) throw nb::value_error(("Records: column '" + name + "' has the wrong length").c_str());
            if (arr.dtype() == nb::dtype<double>()) c.kind = Column::F64;
            else if (arr.dtype() == nb::dtype<int64_t>()) c.kind = Column::I64;
            else throw nb::type_error(("Records: column '" + name + "' must be float64 or int64").c_str());
            c.data = arr.data();
            for (size_t d = 1; d < arr.ndim(); ++d) {
                c.shape.push_back(arr.shape(d));
                c.stride *= arr.shape(d);
            }
            c.obj = nb::borrow(h);  // keeps the buffer alive
        } else if (nb::isinstance<Records>(h)) {
            c.kind = Column::RECORDS;
            c.sub = &nb::cast<const Records&>(h).spec;
            if (c.sub->n != n) throw nb::value_error(("Records: column '" + name + "' has the wrong length").c_str());
            c.obj = nb::borrow(h);  // keeps the nested description alive
        } else if (nb::isinstance<nb::list>(h) || nb::isinstance<nb::tuple>(h)) {
            if (nb::len(h) != n) throw nb::value_error(("Records: column '" + name + "' has the wrong length").c_str());
            c.kind = Column::OBJECTS;
            c.obj = nb::borrow(h);
        } else {
            c.kind = Column::CONSTANT;
            c.obj = nb::borrow(h);
        }
        s.cols.push_back(std::move(c));
    }
}

nb::list build(const Records& rec) {
    const Spec& s = rec.spec;
    PyObject* out = PyList_New(static_cast<Py_ssize_t>(s.n));
    if (!out) throw nb::python_error();
    for (size_t r = 0; r < s.n; ++r) {
        PyObject* d = build_record(s, r);
        if (!d) {
            Py_DECREF(out);
            throw nb::python_error();
        }
        PyList_SET_ITEM(out, static_cast<Py_ssize_t>(r), d);
    }
    return nb::steal<nb::list>(out);
}

// The numbers at p with the given shape (from dimension d on) as nested tuples
// (a number itself for a scalar field).
template <typename T>
PyObject* nested_tuple(const T* p, const std::vector<size_t>& shape, size_t d, size_t& at) {
    if (d == shape.size()) {
        if constexpr (std::is_same_v<T, double>) return PyFloat_FromDouble(p[at++]);
        else return PyLong_FromLongLong(static_cast<long long>(p[at++]));
    }
    PyObject* t = PyTuple_New(static_cast<Py_ssize_t>(shape[d]));
    if (!t) return nullptr;
    for (size_t k = 0; k < shape[d]; ++k) {
        PyObject* item = nested_tuple(p, shape, d + 1, at);
        if (!item) {
            Py_DECREF(t);
            return nullptr;
        }
        PyTuple_SET_ITEM(t, static_cast<Py_ssize_t>(k), item);
    }
    return t;
}

// n instances of cls (a class with __slots__) with their attributes set from
// columns, without calling __init__: what iterating a block's loci costs is
// then one allocation per object and per number.  A numeric column gives a
// number per record (nested tuples for more axes), a list or tuple one object
// per record, anything else the same object in every record; `shared`
// attributes are the same object (an array too) in every instance.  Every
// attribute must be a data descriptor of cls (a slot).
nb::list instances(nb::handle cls, size_t n, nb::dict columns, nb::dict shared) {
    if (!PyType_Check(cls.ptr())) throw nb::type_error("instances: cls must be a class");
    PyTypeObject* type = reinterpret_cast<PyTypeObject*>(cls.ptr());
    Spec s;
    parse(s, n, columns);
    for (auto [k, v] : shared) {
        if (!nb::isinstance<nb::str>(k)) throw nb::type_error("instances: names must be str");
        s.keys.push_back(nb::borrow(k));
        s.key_json.emplace_back();
        Column c;
        c.obj = nb::borrow(v);
        s.cols.push_back(std::move(c));
    }
    std::vector<nb::object> descrs;
    for (size_t k = 0; k < s.cols.size(); ++k) {
        if (s.cols[k].kind == Column::RECORDS) throw nb::type_error("instances: no Records columns");
        nb::object d = nb::steal(PyObject_GetAttr(cls.ptr(), s.keys[k].ptr()));
        if (!d) PyErr_Clear();
        if (!d || !Py_TYPE(d.ptr())->tp_descr_set)
            throw nb::type_error(("instances: '" + nb::cast<std::string>(s.keys[k]) + "' is not a slot of the class").c_str());
        descrs.push_back(std::move(d));
    }
    PyObject* out = PyList_New(static_cast<Py_ssize_t>(n));
    if (!out) throw nb::python_error();
    nb::object keep = nb::steal(out);
    for (size_t r = 0; r < n; ++r) {
        PyObject* o = type->tp_alloc(type, 0);
        if (!o) throw nb::python_error();
        PyList_SET_ITEM(out, static_cast<Py_ssize_t>(r), o);
        for (size_t k = 0; k < s.cols.size(); ++k) {
            const Column& c = s.cols[k];
            PyObject* v;
            size_t at = 0;
            if (c.kind == Column::F64) v = nested_tuple(static_cast<const double*>(c.data) + r * c.stride, c.shape, 0, at);
            else if (c.kind == Column::I64) v = nested_tuple(static_cast<const int64_t*>(c.data) + r * c.stride, c.shape, 0, at);
            else v = value(c, r);
            if (!v) throw nb::python_error();
            int rc = Py_TYPE(descrs[k].ptr())->tp_descr_set(descrs[k].ptr(), o, v);
            Py_DECREF(v);
            if (rc != 0) throw nb::python_error();
        }
    }
    return nb::borrow<nb::list>(out);
}

nb::bytes dumps(nb::handle obj, int indent, int threads) {
    Writer w;
    w.indent = indent;
    w.threads = threads;
    w.value(obj.ptr(), 0);
    return w.bytes();
}

}  // namespace

void bind_records(nb::module_& m) {
    using namespace nb::literals;
    nb::class_<Records>(m, "Records",
                        "n records {key: column}, described by columns, not built: a numeric column (float64/int64 "
                        "array, first axis the records) gives nested lists, a list or tuple one object per record, "
                        "a Records one nested record per record, anything else the same object in every record.")
        .def("__init__", [](Records* self, size_t n, nb::dict columns) {
            // Parsed first: a Records is constructed only once its columns are
            // valid (nanobind never destroys one whose __init__ threw).
            Spec spec;
            parse(spec, n, columns);
            new (self) Records{std::move(spec)};
        }, "n"_a, "columns"_a)
        .def("__len__", [](const Records& r) { return r.spec.n; })
        .def("build", &build, "The records as a list of dicts.");
    nb::class_<JsonChain>(m, "JsonChain", "Parts (Records or sequences) that dumps writes as one JSON array.")
        .def("__init__", [](JsonChain* self, nb::list parts) {
            new (self) JsonChain();
            for (nb::handle p : parts) self->parts.push_back(nb::borrow(p));
        }, "parts"_a);
    m.def("instances", &instances, "cls"_a, "n"_a, "columns"_a, "shared"_a,
          "n instances of a class with __slots__, their slots set from columns {name: column} without __init__: "
          "a numeric column gives a number per record (nested tuples for more axes), a list or tuple one object "
          "per record, anything else the same object in every record; shared {name: object}: the same object "
          "(an array too) in every instance.");
    m.def("dumps", &dumps, "obj"_a, "indent"_a = -1, "threads"_a = 1,
          "JSON bytes of obj (dicts with str keys, lists, tuples, str, int, float, bool, None, numpy values, Records, "
          "JsonChain), as json.dumps(obj, indent=indent) writes them, or compact (',', ':') for indent < 0; "
          "thousands of records of numbers are written on up to `threads` threads without the GIL.");
}

}  // namespace rangeloc
