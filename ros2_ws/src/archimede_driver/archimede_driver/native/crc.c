/* The Dynamixel Protocol 2.0 CRC-16 (polynomial 0x8005, initial 0, no reflection), compiled.
 *
 * Why: every packet on the bus is checked on both ends, and at 1 Mbit/s the pure-Python loop
 * (protocol.crc16, which stays the reference and the fallback) costs more than the bytes' wire
 * time. crc16(data, crc=0) -> int, for any object with the buffer protocol. */
#define PY_SSIZE_T_CLEAN
#include <Python.h>

static unsigned short table[256];

static PyObject *crc16(PyObject *self, PyObject *args)
{
    Py_buffer view;
    unsigned int crc = 0;
    if (!PyArg_ParseTuple(args, "y*|I", &view, &crc)) return NULL;
    const unsigned char *p = view.buf;
    crc &= 0xFFFF;
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t i = 0; i < view.len; i++) crc = ((crc << 8) ^ table[((crc >> 8) ^ p[i]) & 0xFF]) & 0xFFFF;
    Py_END_ALLOW_THREADS
    PyBuffer_Release(&view);
    return PyLong_FromUnsignedLong(crc);
}

static PyMethodDef methods[] = {
    {"crc16", crc16, METH_VARARGS, "Protocol 2.0 CRC-16 of a bytes-like object, continuing from crc."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_crc", NULL, -1, methods};

PyMODINIT_FUNC PyInit__crc(void)
{
    for (unsigned int i = 0; i < 256; i++) {
        unsigned int c = i << 8;
        for (int k = 0; k < 8; k++) c = (c & 0x8000) ? ((c << 1) ^ 0x8005) : (c << 1);
        table[i] = (unsigned short)(c & 0xFFFF);
    }
    return PyModule_Create(&module);
}
