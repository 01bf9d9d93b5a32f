# The C step of a block kernel, as a compiled master loop calls it (cosim/README.md, "The compiled
# direct loop"; hsvl1/kernels.py). A kernel offers it as a PyCapsule named CAPSULE_NAME whose
# pointer is a UnitKernel (valid while the kernel lives; the block holds its kernel):
#
#   load(ctx)              the block's state, read from its Python attributes, into C
#   store(ctx)             the C state written back to those attributes (only what a step changed)
#   step(ctx, t, h, u, y)  do_step(t, h, u[0:n_in]) on the C state, outputs into y[0:n_out]:
#                          1 taken, 0 not handled (nothing changed: the block's Python step is to
#                          run, after store), -1 a Python exception was raised (nothing changed)
#
# Between load and store the Python attributes are stale; the master's loop stores before it
# runs any Python step and at the end of every chunk. The master declares the same struct in
# cosim/engine/_direct_loop.pyx (it imports nothing of this package); the capsule name is the
# contract's version.

ctypedef int (*unit_sync_fn)(void* ctx) except -1
ctypedef int (*unit_step_fn)(void* ctx, double t, double h, const double* u, double* y) except -1

cdef struct UnitKernel:
    void* ctx
    unit_sync_fn load
    unit_sync_fn store
    unit_step_fn step
    Py_ssize_t n_in
    Py_ssize_t n_out

cdef extern from *:
    """
    #define HSVL1_UNIT_KERNEL_CAPSULE "hsvl1.unit_kernel.v1"
    """
    const char* CAPSULE_NAME "HSVL1_UNIT_KERNEL_CAPSULE"

from cpython.pycapsule cimport PyCapsule_New


cdef inline object unit_capsule(UnitKernel* api):
    """The capsule of ``api`` (see above)."""
    return PyCapsule_New(<void*>api, CAPSULE_NAME, NULL)
