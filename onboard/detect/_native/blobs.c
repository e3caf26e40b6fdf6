/* Connected components of a thresholded signal image, with boxes and sub-pixel centroids.
 *
 * The detector's stage 4 (onboard/detect/detector.py, PadDetector._components) in one native
 * pass. The Python path calls cv2.findContours and then loops over the contours in Python; on a
 * 2-core embedded computer that loop costs more than the pixels. Here:
 *
 *   1. binary = sig > thr, labelled 8-connected (two raster passes, union-find);
 *   2. per component its box; a component cut by the window edge is flagged clipped: it is still
 *      reported (a plate cut by the image border may hold a whole ArUco marker) but never gets a
 *      centroid (it would be biased), so it is never a point; boxes larger than max_edge are dropped;
 *   3. components by decreasing box edge (stable in raster order of their first pixel); one whose
 *      box lies inside the box of a larger component (kept or gated out) is dropped: the plate's
 *      inner cells inside its heated margin ring, which findContours' RETR_EXTERNAL leaves out;
 *      so is one whose centre lies in a kept box more than twice its size;
 *   4. the intensity-weighted centroid over the box grown by 2 px, every pixel with sig > wthr
 *      weighing sig (other components' pixels in that patch included, as in the Python path).
 *
 * components(sig, thr, wthr, max_edge, centroids, max_components) -> list of
 *     (u, v, x0, y0, x1, y1, edge, mass, clipped)     window pixel coordinates, box end exclusive
 * sig: C-contiguous 2-D float32 buffer (numpy array). max_edge <= 0: no size gate.
 * Without centroids, and for a clipped component, (u, v) is the box centre in pixel-centre
 * coordinates and mass the box area.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>

#include <stdint.h>
#include <stdlib.h>
#include <string.h>

typedef struct {
    int32_t x0, y0, x1, y1; /* inclusive while labelling */
    int32_t first;          /* raster index of the first pixel: the stable sort key */
    int32_t root;
} Comp;

static int32_t uf_find(int32_t *parent, int32_t a) {
    while (parent[a] != a) {
        parent[a] = parent[parent[a]];
        a = parent[a];
    }
    return a;
}

static void uf_union(int32_t *parent, int32_t a, int32_t b) {
    a = uf_find(parent, a);
    b = uf_find(parent, b);
    if (a < b)
        parent[b] = a;
    else if (b < a)
        parent[a] = b;
}

typedef struct {
    int32_t edge;
    int32_t first;
    int32_t idx;
} Order;

static int order_cmp(const void *pa, const void *pb) {
    const Order *a = pa, *b = pb;
    if (a->edge != b->edge)
        return a->edge > b->edge ? -1 : 1;
    return (a->first > b->first) - (a->first < b->first);
}

static int get_sig(PyObject *obj, Py_buffer *view) {
    if (PyObject_GetBuffer(obj, view, PyBUF_C_CONTIGUOUS | PyBUF_FORMAT) != 0) {
        PyErr_SetString(PyExc_TypeError, "sig must be a C-contiguous 2-D float32 array");
        return -1;
    }
    if (view->ndim != 2 || view->format == NULL || strcmp(view->format, "f") != 0 || view->itemsize != 4) {
        PyErr_Format(PyExc_TypeError, "sig must be a 2-D float32 array (got ndim %d, format '%s')", view->ndim,
                     view->format ? view->format : "?");
        PyBuffer_Release(view);
        return -1;
    }
    if (view->shape[0] <= 0 || view->shape[1] <= 0 || view->shape[0] > INT32_MAX / view->shape[1]) {
        PyErr_SetString(PyExc_ValueError, "sig must be non-empty and under 2^31 pixels");
        PyBuffer_Release(view);
        return -1;
    }
    return 0;
}

static PyObject *components(PyObject *self, PyObject *args, PyObject *kwargs) {
    (void)self;
    static char *kwlist[] = {"sig", "thr", "wthr", "max_edge", "centroids", "max_components", NULL};
    PyObject *sig_obj;
    double thr, wthr, max_edge;
    int centroids, max_components;
    if (!PyArg_ParseTupleAndKeywords(args, kwargs, "Odddpi", kwlist, &sig_obj, &thr, &wthr, &max_edge, &centroids,
                                     &max_components))
        return NULL;
    if (max_components < 0) {
        PyErr_SetString(PyExc_ValueError, "max_components must be >= 0");
        return NULL;
    }
    Py_buffer view;
    if (get_sig(sig_obj, &view) != 0)
        return NULL;
    const int32_t hh = (int32_t)view.shape[0], ww = (int32_t)view.shape[1];
    const float *sig = (const float *)view.buf;
    const float fthr = (float)thr, fwthr = (float)wthr;
    const int32_t n = hh * ww;

    int32_t *label = malloc((size_t)n * sizeof *label);
    int32_t cap = 256, nlab = 0;
    int32_t *parent = malloc((size_t)cap * sizeof *parent);
    Comp *comp = NULL;
    Order *order = NULL;
    int32_t *kept = NULL;
    PyObject *out = NULL;
    if (label == NULL || parent == NULL)
        goto nomem;

    /* 1. first pass: provisional labels, equivalences of the 8-neighbours above and to the left */
    Py_BEGIN_ALLOW_THREADS
    for (int32_t y = 0; y < hh; ++y) {
        const float *row = sig + (size_t)y * ww;
        int32_t *lrow = label + (size_t)y * ww;
        const int32_t *lup = y > 0 ? lrow - ww : NULL;
        for (int32_t x = 0; x < ww; ++x) {
            if (!(row[x] > fthr)) {
                lrow[x] = -1;
                continue;
            }
            int32_t l = -1;
            if (x > 0 && lrow[x - 1] >= 0)
                l = lrow[x - 1];
            if (lup != NULL) {
                const int32_t cand[3] = {x > 0 ? lup[x - 1] : -1, lup[x], x + 1 < ww ? lup[x + 1] : -1};
                for (int k = 0; k < 3; ++k) {
                    if (cand[k] < 0)
                        continue;
                    if (l < 0)
                        l = cand[k];
                    else if (cand[k] != l)
                        uf_union(parent, l, cand[k]);
                }
            }
            if (l < 0) {
                if (nlab == cap) {
                    int32_t *np_ = realloc(parent, (size_t)cap * 2 * sizeof *parent);
                    if (np_ == NULL) {
                        nlab = -1;
                        goto pass_done;
                    }
                    parent = np_;
                    cap *= 2;
                }
                parent[nlab] = nlab;
                l = nlab++;
            }
            lrow[x] = l;
        }
    }
pass_done:;
    Py_END_ALLOW_THREADS
    if (nlab < 0)
        goto nomem;

    /* 2. roots, boxes */
    int32_t ncomp = 0;
    for (int32_t i = 0; i < nlab; ++i) {
        int32_t r = uf_find(parent, i);
        parent[i] = r;
    }
    /* parent[] now maps a label to its root; reuse a second array to number the roots */
    int32_t *root_id = malloc((size_t)(nlab > 0 ? nlab : 1) * sizeof *root_id);
    if (root_id == NULL)
        goto nomem;
    for (int32_t i = 0; i < nlab; ++i)
        root_id[i] = (parent[i] == i) ? ncomp++ : -1;
    comp = malloc((size_t)(ncomp > 0 ? ncomp : 1) * sizeof *comp);
    if (comp == NULL) {
        free(root_id);
        goto nomem;
    }
    for (int32_t c = 0; c < ncomp; ++c) {
        comp[c].x0 = INT32_MAX;
        comp[c].y0 = INT32_MAX;
        comp[c].x1 = -1;
        comp[c].y1 = -1;
        comp[c].first = INT32_MAX;
    }
    for (int32_t y = 0; y < hh; ++y) {
        const int32_t *lrow = label + (size_t)y * ww;
        for (int32_t x = 0; x < ww; ++x) {
            if (lrow[x] < 0)
                continue;
            Comp *c = &comp[root_id[parent[lrow[x]]]];
            if (c->first == INT32_MAX)
                c->first = y * ww + x;
            if (x < c->x0) c->x0 = x;
            if (x > c->x1) c->x1 = x;
            if (y < c->y0) c->y0 = y;
            if (y > c->y1) c->y1 = y;
        }
    }
    free(root_id);

    /* 3. gates, order, nesting */
    order = malloc((size_t)(ncomp > 0 ? ncomp : 1) * sizeof *order);
    kept = malloc((size_t)(ncomp > 0 ? ncomp : 1) * sizeof *kept);
    if (order == NULL || kept == NULL)
        goto nomem;
    int32_t nord = 0;
    for (int32_t c = 0; c < ncomp; ++c) {
        const Comp *k = &comp[c];
        const int32_t w = k->x1 - k->x0 + 1, h = k->y1 - k->y0 + 1, e = w > h ? w : h;
        if (max_edge > 0 && e > max_edge)
            continue;
        order[nord].edge = e;
        order[nord].first = k->first;
        order[nord].idx = c;
        ++nord;
    }
    qsort(order, (size_t)nord, sizeof *order, order_cmp);

    out = PyList_New(0);
    if (out == NULL)
        goto fail;
    int32_t nkept = 0;
    for (int32_t i = 0; i < nord && nkept < max_components; ++i) {
        const Comp *k = &comp[order[i].idx];
        const int32_t w = k->x1 - k->x0 + 1, h = k->y1 - k->y0 + 1, e = order[i].edge;
        const double cx = k->x0 + 0.5 * w, cy = k->y0 + 0.5 * h;
        int inner = 0;
        /* inside another component's box (gated out or not): findContours' RETR_EXTERNAL would not
         * report it; components smaller than this one cannot hold it */
        for (int32_t j = 0; j < ncomp && !inner; ++j) {
            const Comp *b = &comp[j];
            const int32_t bw = b->x1 - b->x0 + 1, bh = b->y1 - b->y0 + 1;
            inner = j != order[i].idx && (bw > w || bh > h) && k->x0 >= b->x0 && k->x1 <= b->x1 && k->y0 >= b->y0
                    && k->y1 <= b->y1;
        }
        for (int32_t j = 0; j < nkept && !inner; ++j) {
            const Comp *b = &comp[kept[j]];
            const int32_t bw = b->x1 - b->x0 + 1, bh = b->y1 - b->y0 + 1, be = bw > bh ? bw : bh;
            const int inside_box = k->x0 >= b->x0 && k->x1 <= b->x1 && k->y0 >= b->y0 && k->y1 <= b->y1 && be > e;
            const int centre_in = be > 2 * e && b->x0 <= cx && cx <= b->x1 + 1 && b->y0 <= cy && cy <= b->y1 + 1;
            inner = inside_box || centre_in;
        }
        if (inner)
            continue;
        kept[nkept++] = order[i].idx;
        const int clipped = k->x0 <= 0 || k->y0 <= 0 || k->x1 + 1 >= ww || k->y1 + 1 >= hh;
        double u, v, mass;
        if (!centroids || clipped) {
            u = cx - 0.5;
            v = cy - 0.5;
            mass = (double)w * h;
        } else {
            const int32_t ex0 = k->x0 - 2 > 0 ? k->x0 - 2 : 0, ey0 = k->y0 - 2 > 0 ? k->y0 - 2 : 0;
            const int32_t ex1 = k->x1 + 3 < ww ? k->x1 + 3 : ww, ey1 = k->y1 + 3 < hh ? k->y1 + 3 : hh;
            double m = 0.0, mx = 0.0, my = 0.0;
            for (int32_t y = ey0; y < ey1; ++y) {
                const float *row = sig + (size_t)y * ww;
                double rs = 0.0, rx = 0.0;
                for (int32_t x = ex0; x < ex1; ++x) {
                    const float s = row[x];
                    if (s > fwthr) {
                        rs += s;
                        rx += (double)s * x;
                    }
                }
                m += rs;
                mx += rx;
                my += rs * y;
            }
            if (!(m > 0.0))
                continue; /* no weight: not a candidate, but its box still hides what it holds */
            u = mx / m;
            v = my / m;
            mass = m;
        }
        PyObject *t = Py_BuildValue("(ddiiiiidO)", u, v, (int)k->x0, (int)k->y0, (int)(k->x1 + 1), (int)(k->y1 + 1),
                                    (int)e, mass, clipped ? Py_True : Py_False);
        if (t == NULL || PyList_Append(out, t) != 0) {
            Py_XDECREF(t);
            Py_CLEAR(out);
            goto fail;
        }
        Py_DECREF(t);
    }
    goto done;

nomem:
    PyErr_NoMemory();
fail:
    Py_CLEAR(out);
done:
    free(label);
    free(parent);
    free(comp);
    free(order);
    free(kept);
    PyBuffer_Release(&view);
    return out;
}

static PyMethodDef methods[] = {
    {"components", (PyCFunction)(void (*)(void))components, METH_VARARGS | METH_KEYWORDS,
     "components(sig, thr, wthr, max_edge, centroids, max_components) -> list of "
     "(u, v, x0, y0, x1, y1, edge, mass, clipped): 8-connected components of sig > thr with boxes "
     "and intensity-weighted centroids; clipped = cut by the window edge, box centre only "
     "(see onboard/detect/_native/blobs.c)."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_blobs", "Native stage 4 of the pad detector.", -1,
                                    methods, NULL, NULL, NULL, NULL};

PyMODINIT_FUNC PyInit__blobs(void) { return PyModule_Create(&module); }
