/* _edges: the ArUco edge refinement of onboard/detect/aruco.py as one native call.
 *
 * refine(img, corners, inner_px, outer_px, min_contrast, max_shift_px) computes exactly what
 * aruco._refine_corners_by_edges_py computes (the reference; read its docstring for the method):
 *
 *   img           2-D C-contiguous float32 buffer (numpy array), the crop the corners live in
 *   corners       8 float64 values, shape (4, 2) or (8,): OpenCV corner order, pixel (x, y)
 *   inner_px      width of the marker's black border, px (finite)
 *   outer_px      width of the heated margin, px (finite)
 *   min_contrast  smallest |outer - inner| intensity step a profile must show
 *   max_shift_px  a corner that would move further keeps its input place
 *
 * Returns a tuple of 8 floats (x0, y0, ..., x3, y3), or None meaning "keep the input corners"
 * (a side shorter than 4 px, fewer than 3 clean crossings on a side, near-parallel adjacent
 * lines). The per-corner max-shift rule is applied here: a kept corner appears in the tuple at its
 * input place. Bad arguments raise TypeError (wrong type or dtype) or ValueError (wrong shape,
 * length, empty image, non-finite corners or widths), each naming the argument.
 *
 * Sampling matches cv2.remap(INTER_LINEAR, BORDER_REPLICATE) with float32 maps as OpenCV 5
 * (and 4.11+) computes it for a float32 image: the maps are float32, ix = floor(x), fx = x - ix in
 * float32 (no INTER_TAB_SIZE quantisation: the new warp kernels interpolate with the exact
 * fraction, checked numerically against the installed cv2), then
 *     v0 = fma(fx, p01 - p00, p00); v1 = fma(fx, p11 - p10, p10); v = fma(fy, v1 - v0, v0)
 * in float32, with the fused multiply-add of OpenCV's AVX2/AVX-512 path (bit-identical samples on
 * such a CPU, checked against the installed cv2); where OpenCV takes a non-FMA SIMD path its
 * samples differ from these in the last float bit, far below the 1e-4 px the results are held to.
 * Everything after sampling is double precision, in numpy's order of operations.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>

#include <math.h>
#include <string.h>

#define MAX_M 32 /* samples per side: clip(shortest side / 2, 4, 32) */
#define MAX_K 25 /* offsets across an edge: -r..r step 0.25 with r <= 3 */

static float fma32(float a, float b, float c)
{
    return fmaf(a, b, c); /* C99 fused multiply-add: one rounding, the hardware instruction via libm */
}

static Py_ssize_t clamp_index(Py_ssize_t i, Py_ssize_t n)
{
    return i < 0 ? 0 : (i >= n ? n - 1 : i);
}

/* One bilinear sample with replicated borders at the float32 rounding of (xd, yd), as cv2.remap
 * reads a float32 map. Coordinates outside [-1, n] give the same value as the clamped coordinate
 * (both neighbours are the border pixel), so clamping first (in double, before the conversion to
 * float) only keeps every conversion defined. */
static float sample(const float *img, Py_ssize_t rows, Py_ssize_t cols, double xd, double yd)
{
    if (!(xd >= -1.0)) xd = -1.0; else if (xd > (double)cols) xd = (double)cols;
    if (!(yd >= -1.0)) yd = -1.0; else if (yd > (double)rows) yd = (double)rows;
    float x = (float)xd, y = (float)yd;
    /* floor without a libm call (floorf is not inlined for baseline x86-64) */
    Py_ssize_t ix = (Py_ssize_t)x, iy = (Py_ssize_t)y;
    ix -= (float)ix > x;
    iy -= (float)iy > y;
    float ax = x - (float)ix, ay = y - (float)iy;
    float p00, p01, p10, p11;
    if (ix >= 0 && ix < cols - 1 && iy >= 0 && iy < rows - 1) {
        const float *row = img + iy * cols + ix;
        p00 = row[0];
        p01 = row[1];
        p10 = row[cols];
        p11 = row[cols + 1];
    } else {
        Py_ssize_t x0 = clamp_index(ix, cols), x1 = clamp_index(ix + 1, cols);
        Py_ssize_t y0 = clamp_index(iy, rows), y1 = clamp_index(iy + 1, rows);
        p00 = img[y0 * cols + x0];
        p01 = img[y0 * cols + x1];
        p10 = img[y1 * cols + x0];
        p11 = img[y1 * cols + x1];
    }
    float v0 = fma32(ax, p01 - p00, p00);
    float v1 = fma32(ax, p11 - p10, p10);
    return fma32(ay, v1 - v0, v0);
}

/* Is a struct-module format string the single native item `code`? */
static int format_is(const char *fmt, char code)
{
    if (fmt == NULL) return code == 'B';
    const unsigned int one = 1;
    const int little = *(const unsigned char *)&one == 1;
    if (*fmt == '@' || *fmt == '=') fmt++;
    else if (*fmt == '<') { if (!little) return 0; fmt++; }
    else if (*fmt == '>' || *fmt == '!') { if (little) return 0; fmt++; }
    return fmt[0] == code && fmt[1] == '\0';
}

static int get_buffer(PyObject *obj, Py_buffer *view, const char *name, char code, const char *dtype)
{
    if (!PyObject_CheckBuffer(obj)) {
        PyErr_Format(PyExc_TypeError, "%s must be a C-contiguous %s array, got %.200s", name, dtype,
                     Py_TYPE(obj)->tp_name);
        return -1;
    }
    if (PyObject_GetBuffer(obj, view, PyBUF_C_CONTIGUOUS | PyBUF_FORMAT) < 0) {
        PyObject *type, *value, *tb;
        PyErr_Fetch(&type, &value, &tb);
        PyErr_NormalizeException(&type, &value, &tb);
        PyErr_Format(PyExc_ValueError, "%s must be a C-contiguous %s array (numpy.ascontiguousarray): %S", name,
                     dtype, value ? value : Py_None);
        Py_XDECREF(type);
        Py_XDECREF(value);
        Py_XDECREF(tb);
        return -1;
    }
    if (!format_is(view->format, code)) {
        PyErr_Format(PyExc_TypeError, "%s must be %s (buffer format '%c'), got format '%s'", name, dtype, code,
                     view->format ? view->format : "B");
        PyBuffer_Release(view);
        return -1;
    }
    return 0;
}

static int get_double(PyObject *obj, const char *name, double *out)
{
    double v = PyFloat_AsDouble(obj);
    if (v == -1.0 && PyErr_Occurred()) {
        PyErr_Clear();
        PyErr_Format(PyExc_TypeError, "%s must be a real number, got %.200s", name, Py_TYPE(obj)->tp_name);
        return -1;
    }
    *out = v;
    return 0;
}

/* Unit eigenvector of the larger eigenvalue of [[a, b], [b, c]] (sign arbitrary, as eigh's). */
static void principal_direction(double a, double b, double c, double *vx, double *vy)
{
    double h = 0.5 * (a - c);
    double s = hypot(h, b);
    double x, y;
    if (h >= 0.0) { x = h + s; y = b; }   /* (lambda - c, b): no cancellation when a >= c */
    else { x = b; y = s - h; }            /* (b, lambda - a) */
    double nrm = hypot(x, y);
    if (!(nrm > 0.0)) { *vx = 0.0; *vy = 1.0; return; } /* isotropic: eigh's second column */
    *vx = x / nrm;
    *vy = y / nrm;
}

static PyObject *refine_impl(const float *img, Py_ssize_t rows, Py_ssize_t cols, const double c[4][2],
                             double inner_px, double outer_px, double min_contrast, double max_shift_px)
{
    const double cx = (((c[0][0] + c[1][0]) + c[2][0]) + c[3][0]) / 4.0;
    const double cy = (((c[0][1] + c[1][1]) + c[2][1]) + c[3][1]) / 4.0;
    double r = 0.8 * (outer_px < inner_px ? outer_px : inner_px);
    r = r < 0.8 ? 0.8 : (r > 3.0 ? 3.0 : r);

    /* offs = np.arange(-r, r + 1e-9, 0.25), filled as numpy fills it */
    double offs[MAX_K];
    const double start = -r, next = start + 0.25, step = next - start;
    int k = (int)ceil(((r + 1e-9) - start) / 0.25);
    if (k > MAX_K) k = MAX_K; /* r <= 3 gives 25 */
    if (k < 7) k = 7;         /* r >= 0.8 gives 7 */
    offs[0] = start;
    offs[1] = next;
    for (int j = 2; j < k; j++) offs[j] = start + j * step;

    double len[4], nx[4], ny[4], ddx[4], ddy[4];
    double min_len = INFINITY;
    for (int s = 0; s < 4; s++) {
        const double *a = c[s], *b = c[(s + 1) % 4];
        ddx[s] = b[0] - a[0];
        ddy[s] = b[1] - a[1];
        len[s] = hypot(ddx[s], ddy[s]);
        if (len[s] < 4.0) Py_RETURN_NONE;
        if (len[s] < min_len) min_len = len[s];
    }
    for (int s = 0; s < 4; s++) {
        const double *a = c[s], *b = c[(s + 1) % 4];
        double ux = ddx[s] / len[s], uy = ddy[s] / len[s];
        nx[s] = -uy;
        ny[s] = ux;
        double dot = nx[s] * (0.5 * (a[0] + b[0]) - cx) + ny[s] * (0.5 * (a[1] + b[1]) - cy);
        if (dot < 0) { nx[s] *= -1.0; ny[s] *= -1.0; } /* outwards */
    }
    double mh = min_len / 2.0;
    int m = (int)(mh < 4.0 ? 4.0 : (mh > 32.0 ? 32.0 : mh));
    double ts[MAX_M];
    const double tstep = (0.85 - 0.15) / (m - 1);
    for (int i = 0; i < m; i++) ts[i] = i * tstep + 0.15;
    ts[m - 1] = 0.85;

    double mean[4][2], dir[4][2];
    for (int s = 0; s < 4; s++) {
        const double *a = c[s];
        double ex[MAX_M], ey[MAX_M];
        int okv[MAX_M];
        int n_ok = 0;
        for (int i = 0; i < m; i++) {
            double px = a[0] + ts[i] * ddx[s], py = a[1] + ts[i] * ddy[s];
            double prof[MAX_K], sgn[MAX_K];
            for (int j = 0; j < k; j++) {
                prof[j] = (double)sample(img, rows, cols, px + offs[j] * nx[s], py + offs[j] * ny[s]);
            }
            double inner = (prof[0] + prof[1]) / 2.0;
            double outer = (prof[k - 2] + prof[k - 1]) / 2.0;
            double contrast = outer - inner;
            double sc = contrast > 0 ? 1.0 : (contrast < 0 ? -1.0 : (contrast == 0 ? 0.0 : NAN));
            double mid = 0.5 * (inner + outer);
            for (int j = 0; j < k; j++) sgn[j] = (prof[j] - mid) * sc;
            int crossings = 0, first = 0;
            for (int j = 0; j + 1 < k; j++) {
                if (sgn[j] < 0 && sgn[j + 1] >= 0) {
                    if (crossings == 0) first = j;
                    crossings++;
                }
            }
            okv[i] = fabs(contrast) > min_contrast && crossings == 1;
            ex[i] = px;
            ey[i] = py;
            if (okv[i]) {
                double s0 = sgn[first], s1 = sgn[first + 1];
                double off = offs[first] + s0 / (s0 - s1) * step;
                ex[i] = px + off * nx[s];
                ey[i] = py + off * ny[s];
                n_ok++;
            }
        }
        if (n_ok < 3) Py_RETURN_NONE;
        double sx = 0.0, sy = 0.0;
        for (int i = 0; i < m; i++) if (okv[i]) { sx += ex[i]; sy += ey[i]; }
        double mx = sx / n_ok, my = sy / n_ok;
        double cxx = 0.0, cxy = 0.0, cyy = 0.0;
        for (int i = 0; i < m; i++) {
            if (!okv[i]) continue;
            double u = ex[i] - mx, v = ey[i] - my;
            cxx += u * u;
            cxy += u * v;
            cyy += v * v;
        }
        mean[s][0] = mx;
        mean[s][1] = my;
        principal_direction(cxx / n_ok, cxy / n_ok, cyy / n_ok, &dir[s][0], &dir[s][1]);
    }

    /* corner i is where side i-1 meets side i */
    double q[4][2];
    for (int i = 0; i < 4; i++) {
        const double *p1 = mean[(i + 3) % 4], *d1 = dir[(i + 3) % 4], *p2 = mean[i], *d2 = dir[i];
        double det = d1[0] * (-d2[1]) - (-d2[0]) * d1[1];
        if (fabs(det) < 1e-6) Py_RETURN_NONE;
        double rx = p2[0] - p1[0], ry = p2[1] - p1[1];
        double t1 = (rx * (-d2[1]) - (-d2[0]) * ry) / det;
        q[i][0] = p1[0] + t1 * d1[0];
        q[i][1] = p1[1] + t1 * d1[1];
    }
    PyObject *out = PyTuple_New(8);
    if (out == NULL) return NULL;
    for (int i = 0; i < 4; i++) {
        int keep = !(hypot(q[i][0] - c[i][0], q[i][1] - c[i][1]) <= max_shift_px);
        for (int e = 0; e < 2; e++) {
            PyObject *f = PyFloat_FromDouble(keep ? c[i][e] : q[i][e]);
            if (f == NULL) { Py_DECREF(out); return NULL; }
            PyTuple_SET_ITEM(out, 2 * i + e, f);
        }
    }
    return out;
}

static PyObject *refine(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    (void)self;
    if (nargs != 6) {
        PyErr_Format(PyExc_TypeError,
                     "refine(img, corners, inner_px, outer_px, min_contrast, max_shift_px) takes 6 positional "
                     "arguments, got %zd", nargs);
        return NULL;
    }
    double inner_px, outer_px, min_contrast, max_shift_px;
    if (get_double(args[2], "inner_px", &inner_px) < 0 || get_double(args[3], "outer_px", &outer_px) < 0 ||
        get_double(args[4], "min_contrast", &min_contrast) < 0 ||
        get_double(args[5], "max_shift_px", &max_shift_px) < 0)
        return NULL;
    if (!isfinite(inner_px) || !isfinite(outer_px)) {
        PyErr_Format(PyExc_ValueError, "%s must be finite", isfinite(inner_px) ? "outer_px" : "inner_px");
        return NULL;
    }

    Py_buffer cb;
    if (get_buffer(args[1], &cb, "corners", 'd', "float64") < 0) return NULL;
    Py_ssize_t n_corner = cb.len / (Py_ssize_t)sizeof(double);
    int shape_ok = (cb.ndim == 1 && cb.shape[0] == 8) || (cb.ndim == 2 && cb.shape[0] == 4 && cb.shape[1] == 2);
    if (!shape_ok) {
        PyErr_Format(PyExc_ValueError, "corners must hold 4 (x, y) pairs, shape (4, 2) or (8,), got %d-D with %zd values",
                     cb.ndim, n_corner);
        PyBuffer_Release(&cb);
        return NULL;
    }
    double c[4][2];
    memcpy(c, cb.buf, sizeof c);
    PyBuffer_Release(&cb);
    for (int i = 0; i < 4; i++) {
        if (!isfinite(c[i][0]) || !isfinite(c[i][1])) {
            PyErr_Format(PyExc_ValueError, "corners must be finite (corner %d is not)", i);
            return NULL;
        }
    }

    Py_buffer ib;
    if (get_buffer(args[0], &ib, "img", 'f', "float32") < 0) return NULL;
    if (ib.ndim != 2) {
        PyErr_Format(PyExc_ValueError, "img must be 2-D, got %d-D", ib.ndim);
        PyBuffer_Release(&ib);
        return NULL;
    }
    if (ib.shape[0] == 0 || ib.shape[1] == 0) {
        PyErr_Format(PyExc_ValueError, "img must not be empty, got shape (%zd, %zd)", ib.shape[0], ib.shape[1]);
        PyBuffer_Release(&ib);
        return NULL;
    }
    PyObject *out = refine_impl((const float *)ib.buf, ib.shape[0], ib.shape[1], (const double(*)[2])c, inner_px,
                                outer_px, min_contrast, max_shift_px);
    PyBuffer_Release(&ib);
    return out;
}

static PyMethodDef methods[] = {
    {"refine", (PyCFunction)(void (*)(void))refine, METH_FASTCALL,
     "refine(img, corners, inner_px, outer_px, min_contrast, max_shift_px) -> tuple of 8 floats or None\n\n"
     "Corners re-estimated from the marker's four outer edges, exactly as\n"
     "onboard.detect.aruco._refine_corners_by_edges_py. img: 2-D C-contiguous float32; corners: 8 float64\n"
     "(shape (4, 2) or (8,)). None means keep the input corners; a corner that would move more than\n"
     "max_shift_px is returned at its input place."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, "_edges",
    "Native ArUco edge refinement (onboard.detect.aruco.refine_corners_by_edges).", -1, methods,
    NULL, NULL, NULL, NULL,
};

PyMODINIT_FUNC PyInit__edges(void)
{
    return PyModule_Create(&module);
}
