# Included by the block kernels (_*_kernel.pyx): reading an input row as the reference accepts it.
from cpython.float cimport PyFloat_AS_DOUBLE, PyFloat_CheckExact
from cpython.list cimport PyList_GET_ITEM, PyList_GET_SIZE
from libc.math cimport isfinite


cdef inline bint read_row(object inputs, double* out, Py_ssize_t n):
    """Copy ``inputs`` into ``out`` when it is a list of exactly ``n`` finite Python floats.

    False otherwise (another type or length, a non-float or non-finite entry): the kernel then
    leaves the step to the reference, which refuses it or handles it (``Block.check_inputs``).
    """
    cdef Py_ssize_t i
    cdef object item
    cdef double v
    if type(inputs) is not list or PyList_GET_SIZE(inputs) != n:
        return False
    for i in range(n):
        item = <object>PyList_GET_ITEM(inputs, i)
        if not PyFloat_CheckExact(item):
            return False
        v = PyFloat_AS_DOUBLE(item)
        if not isfinite(v):
            return False
        out[i] = v
    return True
