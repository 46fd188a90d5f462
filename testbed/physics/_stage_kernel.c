/* The MuJoCo plant's per-stage callback, compiled: the environment's torque on the bus and the
 * wheel drive's law at every integrator stage (testbed/physics/mujoco_plant.py, whose docstring
 * holds the mathematics, and testbed/physics/environment.py). MuJoCo calls it as mjcb_control
 * (a C function pointer, through ctypes), so a stage costs no Python call. Python calls:
 *
 *   callback_address() -> int             the address of the mjcb_control function
 *   bind(token, d_address, solveM, getState, time_sig, qpos, qvel, qfrc_passive, qfrc_bias, ctrl,
 *        scratch, quat, omega, dofs, acts, W_ctrl, dt, environment, orbit_c, J, tau_N, tau_B, orbit,
 *        walk, knot_s)                    a plant's constants (testbed/physics/stage_kernel.py's
 *                                         StageBinding: once per reset, again after another plant)
 *   command(token, t0, u, nu_ref, knots) -> bool
 *                                         one command's values; False: another plant is bound
 *   take_error() -> int                   1: a stage found another MjData, 2: a stage beyond the walk's
 *                                         knots, since the last call (0: none)
 *
 * The arithmetic is the Python callbacks', operation for operation, on IEEE doubles (built with
 * -ffp-contract=off and without the sin/cos builtins, so no fused multiply-add and no sincos):
 * the two give the same bits, which tests/testbed/physics/test_stage_kernel.py checks.
 * MuJoCo's functions come as addresses from the library the mujoco package loaded
 * (mj_solveM, and mj_getState for the stage's time), so no MuJoCo header is needed.
 * Arrays are C-contiguous buffers owned by the Python side, which keeps them alive.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <stdint.h>

#define MAX_WHEELS 32

typedef void (*solve_m_fn)(const void *m, void *d, double *x, const double *y, int n);
typedef void (*get_state_fn)(const void *m, const void *d, double *state, int sig);

static struct {
    long long token;                  /* the bound plant (0: none) */
    void *d;                          /* the MjData it steps */
    solve_m_fn solve_m;
    get_state_fn get_state;
    int time_sig, nv, n, quat, omega;
    double *qpos, *qvel, *qfrc_passive, *qfrc_bias, *ctrl, *f, *x;  /* f, x: nv scratch each */
    long long dofs[MAX_WHEELS], acts[MAX_WHEELS];
    double W[MAX_WHEELS * MAX_WHEELS];  /* controls per wheel-acceleration error, row-major */
    double dt;
    int environment, orbit;
    double orbit_c[8];                /* r, u0, n, cos i, sin i, cos Omega, sin Omega, mu */
    double J[9], tau_N[3], tau_B[3], walk, knot_s;
    /* one command */
    double t0, u[MAX_WHEELS], nu_ref[MAX_WHEELS];
    const double *knots;
    Py_ssize_t n_knots;
    int error;
} K;

/* Environment._walk_xyz */
static void walk_xyz(double t, double w[3]) {
    if (K.walk == 0.0 || !K.knots) { w[0] = w[1] = w[2] = 0.0; return; }
    double s = t > 0.0 ? t / K.knot_s : 0.0;
    Py_ssize_t i = (Py_ssize_t)s;
    if (i + 1 >= K.n_knots) { K.error = 2; w[0] = w[1] = w[2] = 0.0; return; }  /* drawn past the command's end */
    double f = s - (double)i, g = 1.0 - f;
    const double *a = K.knots + 3 * i, *b = a + 3;
    for (int j = 0; j < 3; j++) w[j] = g * a[j] + f * b[j];
}

/* Environment.torque_at_quaternion: the torque in B at time t, attitude qpos[quat..quat+3]. */
static void environment_torque(double t, double tau[3]) {
    const double *q = K.qpos + K.quat;
    double w = q[0], x = q[1], y = q[2], z = q[3];
    double s = sqrt(w * w + x * x + y * y + z * z);
    w /= s; x /= s; y /= s; z /= s;
    /* testbed.geometry.dcm_rows */
    double c00 = 1 - 2 * (y * y + z * z), c01 = 2 * (x * y - w * z), c02 = 2 * (x * z + w * y);
    double c10 = 2 * (x * y + w * z), c11 = 1 - 2 * (x * x + z * z), c12 = 2 * (y * z - w * x);
    double c20 = 2 * (x * z - w * y), c21 = 2 * (y * z + w * x), c22 = 1 - 2 * (x * x + y * y);
    double g0 = 0.0, g1 = 0.0, g2 = 0.0;
    if (K.orbit) {
        const double *o = K.orbit_c;
        double r = o[0], u0 = o[1], n = o[2], ci = o[3], si = o[4], cO = o[5], sO = o[6], mu = o[7];
        double u = u0 + n * t, cu = cos(u), su = sin(u);  /* CircularOrbit.position_xyz */
        double p0 = r * (cO * cu - sO * ci * su), p1 = r * (sO * cu + cO * ci * su), p2 = r * (si * su);
        double r0 = c00 * p0 + c10 * p1 + c20 * p2, r1 = c01 * p0 + c11 * p1 + c21 * p2,
               r2 = c02 * p0 + c12 * p1 + c22 * p2;
        const double *J = K.J;
        double Jr0 = J[0] * r0 + J[1] * r1 + J[2] * r2, Jr1 = J[3] * r0 + J[4] * r1 + J[5] * r2,
               Jr2 = J[6] * r0 + J[7] * r1 + J[8] * r2;
        double rr = r0 * r0 + r1 * r1 + r2 * r2;  /* estimators.gravity_gradient.gravity_gradient_xyz */
        double k = 3.0 * mu / (rr * rr * sqrt(rr));
        g0 = k * (r1 * Jr2 - r2 * Jr1); g1 = k * (r2 * Jr0 - r0 * Jr2); g2 = k * (r0 * Jr1 - r1 * Jr0);
    }
    double wk[3];
    walk_xyz(t, wk);
    const double *n = K.tau_N, *b = K.tau_B;
    tau[0] = g0 + ((c00 * n[0] + c10 * n[1] + c20 * n[2]) + b[0] + wk[0]);
    tau[1] = g1 + ((c01 * n[0] + c11 * n[1] + c21 * n[2]) + b[1] + wk[1]);
    tau[2] = g2 + ((c02 * n[0] + c12 * n[1] + c22 * n[2]) + b[2] + wk[2]);
}

/* mjcb_control: MujocoPlant._external_torque, then MujocoPlant._stage_torque (unlimited drive). */
static void stage(const void *m, void *d) {
    if (d != K.d) { K.error = 1; return; }
    double t;
    K.get_state(m, d, &t, K.time_sig);
    if (K.environment) {
        double tau[3];
        environment_torque(t, tau);
        for (int j = 0; j < 3; j++) K.qfrc_passive[K.omega + j] += tau[j];
    }
    for (int i = 0; i < K.nv; i++) K.f[i] = K.qfrc_passive[i] - K.qfrc_bias[i];
    K.solve_m(m, d, K.x, K.f, 1);
    double half = 0.5 * K.dt, s = half * nearbyint((t - K.t0) / half);  /* Python's round: half to even */
    double err[MAX_WHEELS];
    for (int i = 0; i < K.n; i++) {
        double u = K.u[i];
        err[i] = (u + ((K.nu_ref[i] + u * s) - K.qvel[K.dofs[i]]) / K.dt) - K.x[K.dofs[i]];
    }
    for (int i = 0; i < K.n; i++) {
        double acc = 0.0;
        for (int j = 0; j < K.n; j++) acc += K.W[K.n * i + j] * err[j];
        K.ctrl[K.acts[i]] = acc;
    }
}

static PyObject *callback_address(PyObject *self, PyObject *args) {
    return PyLong_FromVoidPtr((void *)stage);
}

/* The number of `itemsize`-byte items of a contiguous buffer, or -1 with an exception. */
static Py_ssize_t items_of(PyObject *obj, Py_ssize_t itemsize) {
    Py_buffer view;
    if (PyObject_GetBuffer(obj, &view, PyBUF_C_CONTIGUOUS) < 0) return -1;
    Py_ssize_t count = view.len / itemsize;
    PyBuffer_Release(&view);
    return count;
}

/* A contiguous float64 (or int64) buffer of exactly `count` items, or NULL with an exception. */
static void *buffer_of(PyObject *obj, Py_ssize_t count, int writable, const char *name) {
    Py_buffer view;
    if (PyObject_GetBuffer(obj, &view, PyBUF_C_CONTIGUOUS | (writable ? PyBUF_WRITABLE : 0)) < 0) return NULL;
    void *ptr = view.buf;
    Py_ssize_t len = view.len;
    PyBuffer_Release(&view);  /* the owner keeps the memory: MjData's arrays, or the plant's */
    if (count >= 0 && len != count * 8) {
        PyErr_Format(PyExc_ValueError, "%s must hold %zd 8-byte items, got %zd bytes", name, count, len);
        return NULL;
    }
    return ptr;
}

static PyObject *bind(PyObject *self, PyObject *args) {
    long long token;
    unsigned long long d, solve_m, get_state;
    int time_sig, quat, omega, environment, orbit;
    double dt, walk, knot_s;
    PyObject *qpos, *qvel, *qfrc_passive, *qfrc_bias, *ctrl, *scratch, *dofs, *acts, *W, *orbit_c, *J, *tau_N, *tau_B;
    if (!PyArg_ParseTuple(args, "LKKKiOOOOOOiiOOOdpOOOOpdd", &token, &d, &solve_m, &get_state, &time_sig, &qpos,
                          &qvel, &qfrc_passive, &qfrc_bias, &ctrl, &scratch, &quat, &omega, &dofs, &acts, &W, &dt,
                          &environment, &orbit_c, &J, &tau_N, &tau_B, &orbit, &walk, &knot_s))
        return NULL;
    Py_ssize_t nv = items_of(qfrc_bias, 8), n = items_of(dofs, 8);
    if (nv < 0 || n < 0) return NULL;
    if (n < 1 || n > MAX_WHEELS) return PyErr_Format(PyExc_ValueError, "1 to %d wheels, got %zd", MAX_WHEELS, n);
    double *p_W, *p_orbit, *p_J, *p_N, *p_B, *p_scratch;
    long long *p_dofs, *p_acts;
    K.token = 0;
    if (!(K.qpos = buffer_of(qpos, -1, 0, "qpos")) || !(K.qvel = buffer_of(qvel, nv, 0, "qvel"))
        || !(K.qfrc_passive = buffer_of(qfrc_passive, nv, 1, "qfrc_passive"))
        || !(K.qfrc_bias = buffer_of(qfrc_bias, nv, 0, "qfrc_bias")) || !(K.ctrl = buffer_of(ctrl, -1, 1, "ctrl"))
        || !(p_scratch = buffer_of(scratch, 2 * nv, 1, "scratch")) || !(p_dofs = buffer_of(dofs, n, 0, "dofs"))
        || !(p_acts = buffer_of(acts, n, 0, "acts")) || !(p_W = buffer_of(W, n * n, 0, "W_ctrl"))
        || !(p_orbit = buffer_of(orbit_c, 8, 0, "orbit")) || !(p_J = buffer_of(J, 9, 0, "J"))
        || !(p_N = buffer_of(tau_N, 3, 0, "tau_N")) || !(p_B = buffer_of(tau_B, 3, 0, "tau_B")))
        return NULL;
    K.d = (void *)(uintptr_t)d;
    K.solve_m = (solve_m_fn)(uintptr_t)solve_m;
    K.get_state = (get_state_fn)(uintptr_t)get_state;
    K.time_sig = time_sig; K.nv = (int)nv; K.n = (int)n; K.quat = quat; K.omega = omega;
    K.f = p_scratch; K.x = p_scratch + nv;
    for (Py_ssize_t i = 0; i < n; i++) { K.dofs[i] = p_dofs[i]; K.acts[i] = p_acts[i]; }
    for (Py_ssize_t i = 0; i < n * n; i++) K.W[i] = p_W[i];
    K.dt = dt; K.environment = environment; K.orbit = orbit; K.walk = walk; K.knot_s = knot_s;
    for (int i = 0; i < 8; i++) K.orbit_c[i] = p_orbit[i];
    for (int i = 0; i < 9; i++) K.J[i] = p_J[i];
    for (int i = 0; i < 3; i++) { K.tau_N[i] = p_N[i]; K.tau_B[i] = p_B[i]; }
    K.knots = NULL; K.n_knots = 0; K.error = 0;
    K.token = token;
    Py_RETURN_NONE;
}

static PyObject *command(PyObject *self, PyObject *args) {
    long long token;
    double t0;
    PyObject *u, *nu_ref, *knots;
    if (!PyArg_ParseTuple(args, "LdOOO", &token, &t0, &u, &nu_ref, &knots)) return NULL;
    if (token != K.token) Py_RETURN_FALSE;
    double *p_u, *p_r;
    if (!(p_u = buffer_of(u, K.n, 0, "u")) || !(p_r = buffer_of(nu_ref, K.n, 0, "nu_ref"))) return NULL;
    for (int i = 0; i < K.n; i++) { K.u[i] = p_u[i]; K.nu_ref[i] = p_r[i]; }
    K.t0 = t0;
    if (knots == Py_None) { K.knots = NULL; K.n_knots = 0; }
    else {
        Py_buffer view;
        if (PyObject_GetBuffer(knots, &view, PyBUF_C_CONTIGUOUS) < 0) return NULL;
        K.knots = view.buf;
        K.n_knots = view.len / 24;
        PyBuffer_Release(&view);
        if (K.n_knots < 2) { K.knots = NULL; return PyErr_Format(PyExc_ValueError, "the walk needs two knots"); }
    }
    Py_RETURN_TRUE;
}

static PyObject *take_error(PyObject *self, PyObject *args) {
    int e = K.error;
    K.error = 0;
    return PyLong_FromLong(e);
}

static PyMethodDef methods[] = {
    {"callback_address", callback_address, METH_NOARGS, "The address of the mjcb_control function."},
    {"bind", bind, METH_VARARGS, "Bind a plant's constants (see the file's header)."},
    {"command", command, METH_VARARGS, "One command's values; False where another plant is bound."},
    {"take_error", take_error, METH_NOARGS,
     "Since the last call: 1 where a stage found another MjData, 2 where one ran past the walk's knots, else 0."},
    {NULL, NULL, 0, NULL}};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_stage_kernel",
                                    "The MuJoCo plant's per-stage callback, compiled.", -1, methods};

PyMODINIT_FUNC PyInit__stage_kernel(void) { return PyModule_Create(&module); }
