/* The flight's control loop in C: the reference, the cascaded controller, the mixer and the physics steps of
 * one move or one rate command in one call (mjfrontal/sim/native.py builds and loads this with ctypes).
 *
 * Every expression is the Python reference's (trajectory.py, controller.py, flight.py) written in the same
 * order, compiled with -ffp-contract=off and without -ffast-math, so both round alike: the tests hold the two
 * to the same poses and metrics. Python's x ** 2 is libm's pow, called through a pointer the compiler cannot
 * fold into x * x. */
#include <math.h>
#include <string.h>

#include <mujoco/mujoco.h>

#define MJF_FLIGHT_ABI 1
#define MJF_PI 3.141592653589793 /* math.pi */

static double (*volatile pow_)(double, double) = pow;

/* Python's min/max over floats: the first argument unless a later one is strictly smaller (larger). */
static double pmin(double a, double b) { return b < a ? b : a; }
static double pmax(double a, double b) { return b > a ? b : a; }

typedef struct {
    /* GeometricController._k */
    double kp, kv, m, g, jx, jy, jz, kr0, kr1, kr2, kw0, kw1, kw2, half_rate, rate;
    double mix[16]; /* ThrustMixer._flat */
    double top, yaw_gain;
    double center[3];
    double radius, dt, tol2, vtol2, substeps;
} Config;

typedef struct {
    double lo, hi, acc, jerk_step, dt, gain; /* _RateAxis constants */
    double angle, rate, accel;               /* its state, in and out */
} Axis;

typedef struct {
    double mode;                             /* 0: a move (SphereMove), 1: rates (RateReference) */
    double e0, a0, r0, de, da, dr, duration; /* SphereMove */
    double goal[3];
    double tilt_cmd, pan_cmd, yaw, rate_radius; /* RateReference */
    Axis tilt, pan;
    double rate_ff[3];                       /* GeometricController._rate_ff, in and out */
    /* out */
    double ticks, settled, max_dev, max_err2, impulse, max_thrust, collided;
    double warnings, finite; /* MuJoCo warnings raised during the flight; the state ended finite */
} Flight;

static int warnings(const mjData* d) {
    int n = 0;
    for (int i = 0; i < mjNWARNING; i++) n += d->warning[i].number;
    return n;
}

int mjf_flight_abi(void) { return MJF_FLIGHT_ABI; }
int mjf_flight_sizes(void) { return (int)(sizeof(Config) * 1000 + sizeof(Flight)); }
int mjf_header_version(void) { return mjVERSION_HEADER; }
int mjf_library_version(void) { return mj_version(); }
void* mjf_mj_step_address(void) { return (void*)mj_step; }

/* The model and data behind the pointers are the ones Python sees: sizes and the qpos buffer agree. */
int mjf_check(const mjModel* m, const mjData* d, int nq, int nv, int nu, const double* qpos) {
    return m->nq == nq && m->nv == nv && m->nu == nu && d->qpos == qpos;
}

/* trajectory.sphere_reference */
static void sphere_reference(const double* center, double e, double a, double r, double de, double da, double dr,
                             double dde, double dda, double ddr, double* out) {
    double ce = cos(e), se = sin(e), ca = cos(a), sa = sin(a);
    double dx = ce * ca, dy = ce * sa, dz = se;
    double dex = -se * ca, dey = -se * sa, dez = ce;
    double dax = -ce * sa, day = ce * ca;
    double vx = r * (dex * de + dax * da) + dr * dx;
    double vy = r * (dey * de + day * da) + dr * dy;
    double vz = r * dez * de + dr * dz;
    double de2 = de * de, da2 = da * da, deda = 2.0 * de * da;
    double ax = (r * (-dx * de2 + se * sa * deda - dx * da2 + dex * dde + dax * dda)
                 + 2.0 * dr * (dex * de + dax * da) + ddr * dx);
    double ay = (r * (-dy * de2 - se * ca * deda - dy * da2 + dey * dde + day * dda)
                 + 2.0 * dr * (dey * de + day * da) + ddr * dy);
    double az = r * (-dz * de2 + dez * dde) + 2.0 * dr * dez * de + ddr * dz;
    out[0] = center[0] + r * dx; out[1] = center[1] + r * dy; out[2] = center[2] + r * dz;
    out[3] = vx; out[4] = vy; out[5] = vz; out[6] = ax; out[7] = ay; out[8] = az; out[9] = -ca; out[10] = -sa;
}

/* SphereMove.__call__ */
static void move_reference(const Config* c, const Flight* f, double t, double* out) {
    double T = f->duration, s, sd, sdd;
    if (t >= T) {
        s = 1.0; sd = 0.0; sdd = 0.0;
    } else {
        double u = t / T, u2 = u * u, v = 1.0 - u;
        s = u2 * u2 * (35.0 - 84.0 * u + 70.0 * u2 - 20.0 * u2 * u);
        sd = 140.0 * u2 * u * v * v * v / T;
        sdd = 420.0 * u2 * v * v * (1.0 - 2.0 * u) / (T * T);
    }
    double de = f->de, da = f->da, dr = f->dr;
    sphere_reference(c->center, f->e0 + de * s, f->a0 + da * s, f->r0 + dr * s, de * sd, da * sd, dr * sd,
                     de * sdd, da * sdd, dr * sdd, out);
}

/* _RateAxis._stoppable and .step */
static double stoppable(const Axis* x, double room) {
    double a = x->acc, k = 0.35 * x->gain;
    return a * (sqrt(1.0 / (k * k) + 2.0 * room / a) - 1.0 / k);
}

static void axis_step(Axis* x, double command) {
    if (command > 0.0)
        command = pmin(command, stoppable(x, pmax(0.0, x->hi - x->angle)));
    else if (command < 0.0)
        command = pmax(command, -stoppable(x, pmax(0.0, x->angle - x->lo)));
    double target = x->gain * (command - x->rate);
    target = pmax(-x->acc, pmin(x->acc, target));
    double js = x->jerk_step;
    double accel = x->accel + pmax(-js, pmin(js, target - x->accel));
    double dt = x->dt;
    double angle = x->angle + (x->rate + 0.5 * accel * dt) * dt;
    double rate = x->rate + accel * dt;
    if (angle >= x->hi || angle <= x->lo) {
        angle = pmin(x->hi, pmax(x->lo, angle)); rate = 0.0; accel = 0.0;
    }
    x->angle = angle; x->rate = rate; x->accel = accel;
}

/* RateReference.current */
static void rate_reference(const Config* c, const Flight* f, double* out) {
    double k = MJF_PI / 180.0;
    const Axis *t = &f->tilt, *p = &f->pan;
    sphere_reference(c->center, -t->angle * k, (p->angle + f->yaw) * k, f->rate_radius, -t->rate * k, p->rate * k,
                     0.0, -t->accel * k, p->accel * k, 0.0, out);
}

/* controller._attitude */
static void attitude(double fx, double fy, double fz, double cx, double cy, double* b) {
    double n = sqrt(fx * fx + fy * fy + fz * fz);
    double b3x = fx / n, b3y = fy / n, b3z = fz / n;
    double b2x = -b3z * cy, b2y = b3z * cx, b2z = b3x * cy - b3y * cx;
    n = sqrt(b2x * b2x + b2y * b2y + b2z * b2z);
    b2x = b2x / n; b2y = b2y / n; b2z = b2z / n;
    b[0] = b2y * b3z - b2z * b3y; b[1] = b2z * b3x - b2x * b3z; b[2] = b2x * b3y - b2y * b3x;
    b[3] = b2x; b[4] = b2y; b[5] = b2z; b[6] = b3x; b[7] = b3y; b[8] = b3z;
}

/* ThrustMixer.__call__ */
static void mixer(const Config* c, double thrust, double mx, double my, double mz, double* out) {
    const double* q = c->mix;
    double a0 = q[0], b0 = q[1], c0 = q[2], d0 = q[3], a1 = q[4], b1 = q[5], c1 = q[6], d1 = q[7];
    double a2 = q[8], b2 = q[9], c2 = q[10], d2 = q[11], a3 = q[12], b3 = q[13], c3 = q[14], d3 = q[15];
    double top = c->top;
    double f0 = a0 * thrust + b0 * mx + c0 * my;
    double f1 = a1 * thrust + b1 * mx + c1 * my;
    double f2 = a2 * thrust + b2 * mx + c2 * my;
    double f3 = a3 * thrust + b3 * mx + c3 * my;
    double lo = pmin(pmin(pmin(f0, f1), f2), f3), hi = pmax(pmax(pmax(f0, f1), f2), f3);
    if (hi - lo > top) {
        double k = top / (hi - lo);
        double s = 0.5 * top - k * 0.5 * (lo + hi);
        f0 = s + k * f0; f1 = s + k * f1; f2 = s + k * f2; f3 = s + k * f3;
    } else if (lo < 0.0) {
        f0 = f0 - lo; f1 = f1 - lo; f2 = f2 - lo; f3 = f3 - lo;
    } else if (hi > top) {
        double s = hi - top;
        f0 = f0 - s; f1 = f1 - s; f2 = f2 - s; f3 = f3 - s;
    }
    double room = pmin(pmin(pmin(pmin(pmin(pmin(pmin(f0, f1), f2), f3), top - f0), top - f1), top - f2), top - f3)
                  / c->yaw_gain;
    mz = mz > room ? room : mz < -room ? -room : mz;
    f0 = f0 + d0 * mz; f1 = f1 + d1 * mz; f2 = f2 + d2 * mz; f3 = f3 + d3 * mz;
    out[0] = f0 < 0.0 ? 0.0 : f0 > top ? top : f0;
    out[1] = f1 < 0.0 ? 0.0 : f1 > top ? top : f1;
    out[2] = f2 < 0.0 ? 0.0 : f2 > top ? top : f2;
    out[3] = f3 < 0.0 ? 0.0 : f3 > top ? top : f3;
}

/* GeometricController.__call__; ``f`` is the attitude of ``ref`` (the last tick's ``n``), ``n`` is filled in. */
static void control(const Config* c, Flight* fl, const double* s, const double* ref, const double* ref_next,
                    const double* f, double* n, double* out) {
    double kp = c->kp, kv = c->kv, m = c->m, g = c->g, jx = c->jx, jy = c->jy, jz = c->jz;
    double kr0 = c->kr0, kr1 = c->kr1, kr2 = c->kr2, kw0 = c->kw0, kw1 = c->kw1, kw2 = c->kw2;
    double half_rate = c->half_rate, rate = c->rate;
    double px = s[0], py = s[1], pz = s[2], qw = s[3], qx = s[4], qy = s[5], qz = s[6];
    double vx = s[7], vy = s[8], vz = s[9], wx = s[10], wy = s[11], wz = s[12];
    double r00 = 1 - 2 * (qy * qy + qz * qz), r01 = 2 * (qx * qy - qw * qz), r02 = 2 * (qx * qz + qw * qy);
    double r10 = 2 * (qx * qy + qw * qz), r11 = 1 - 2 * (qx * qx + qz * qz), r12 = 2 * (qy * qz - qw * qx);
    double r20 = 2 * (qx * qz - qw * qy), r21 = 2 * (qy * qz + qw * qx), r22 = 1 - 2 * (qx * qx + qy * qy);
    double rx = ref[0], ry = ref[1], rz = ref[2], rvx = ref[3], rvy = ref[4], rvz = ref[5];
    double rax = ref[6], ray = ref[7], raz = ref[8], cx = ref[9], cy = ref[10];

    double fx = m * (rax - kp * (px - rx) - kv * (vx - rvx));
    double fy = m * (ray - kp * (py - ry) - kv * (vy - rvy));
    double fz = m * (raz + g - kp * (pz - rz) - kv * (vz - rvz));
    if (fz < 0.2 * m * g) fz = 0.2 * m * g;
    double thrust = fx * r02 + fy * r12 + fz * r22;
    double b[9];
    attitude(fx, fy, fz, cx, cy, b);
    double b1x = b[0], b1y = b[1], b1z = b[2], b2x = b[3], b2y = b[4], b2z = b[5], b3x = b[6], b3y = b[7],
           b3z = b[8];

    attitude(m * ref_next[6], m * ref_next[7], m * (ref_next[8] + g), ref_next[9], ref_next[10], n);
    double f0 = f[0], f1 = f[1], f2 = f[2], f3 = f[3], f4 = f[4], f5 = f[5], f6 = f[6], f7 = f[7], f8 = f[8];
    double odx = ((f6 * n[3] + f7 * n[4] + f8 * n[5]) - (f3 * n[6] + f4 * n[7] + f5 * n[8])) * half_rate;
    double ody = ((f0 * n[6] + f1 * n[7] + f2 * n[8]) - (f6 * n[0] + f7 * n[1] + f8 * n[2])) * half_rate;
    double odz = ((f3 * n[0] + f4 * n[1] + f5 * n[2]) - (f0 * n[3] + f1 * n[4] + f2 * n[5])) * half_rate;
    double pdx = fl->rate_ff[0], pdy = fl->rate_ff[1], pdz = fl->rate_ff[2];
    fl->rate_ff[0] = odx; fl->rate_ff[1] = ody; fl->rate_ff[2] = odz;
    double adx = (odx - pdx) * rate, ady = (ody - pdy) * rate, adz = (odz - pdz) * rate;
    double ox = f0 * odx + f3 * ody + f6 * odz;
    double oy = f1 * odx + f4 * ody + f7 * odz;
    double oz = f2 * odx + f5 * ody + f8 * odz;
    double ax = f0 * adx + f3 * ady + f6 * adz;
    double ay = f1 * adx + f4 * ady + f7 * adz;
    double az = f2 * adx + f5 * ady + f8 * adz;

    double a01 = b1x * r01 + b1y * r11 + b1z * r21, a10 = b2x * r00 + b2y * r10 + b2z * r20;
    double a02 = b1x * r02 + b1y * r12 + b1z * r22, a20 = b3x * r00 + b3y * r10 + b3z * r20;
    double a12 = b2x * r02 + b2y * r12 + b2z * r22, a21 = b3x * r01 + b3y * r11 + b3z * r21;
    double ewx = wx - (r00 * ox + r10 * oy + r20 * oz);
    double ewy = wy - (r01 * ox + r11 * oy + r21 * oz);
    double ewz = wz - (r02 * ox + r12 * oy + r22 * oz);

    double mx = -kr0 * 0.5 * (a21 - a12) - kw0 * ewx + (jz - jy) * wy * wz + jx * (r00 * ax + r10 * ay + r20 * az);
    double my = -kr1 * 0.5 * (a02 - a20) - kw1 * ewy + (jx - jz) * wz * wx + jy * (r01 * ax + r11 * ay + r21 * az);
    double mz = -kr2 * 0.5 * (a10 - a01) - kw2 * ewz + (jy - jx) * wx * wy + jz * (r02 * ax + r12 * ay + r22 * az);
    mixer(c, thrust, mx, my, mz, out);
}

static void reference(const Config* c, Flight* f, int k, double* out) {
    if (f->mode == 0.0) {
        move_reference(c, f, k * c->dt, out);
    } else {
        if (k) {
            axis_step(&f->tilt, f->tilt_cmd);
            axis_step(&f->pan, f->pan_cmd);
        }
        rate_reference(c, f, out);
    }
}

/* Flight._fly over ticks 0..n_max: a move (mode 0) stops at the first tick settled at its goal; rates (mode 1)
 * run every tick and judge the last one against the reference. Leaves positions and cameras computed. */
void mjf_fly(const mjModel* model, mjData* d, const Config* c, Flight* f, int n_max) {
    double r[11], rn[11], att[9], att_next[9], s[13], out[4];
    double cx = c->center[0], cy = c->center[1], cz = c->center[2];
    double radius = c->radius, dt = c->dt, tol2 = c->tol2, vtol2 = c->vtol2;
    double max_dev = 0.0, max_err2 = 0.0, impulse = 0.0, max_thrust = 0.0;
    int collided = 0, settled = 0, substeps = (int)c->substeps, goal = f->mode == 0.0, k, warnings0 = warnings(d);
    reference(c, f, 0, r);
    attitude(c->m * r[6], c->m * r[7], c->m * (r[8] + c->g), r[9], r[10], att);
    for (k = 0; k <= n_max; k++) {
        const double *qpos = d->qpos, *qvel = d->qvel;
        double px = qpos[0], py = qpos[1], pz = qpos[2];
        double vx = qvel[0], vy = qvel[1], vz = qvel[2];
        double ex = px - r[0], ey = py - r[1], ez = pz - r[2];
        double err2 = ex * ex + ey * ey + ez * ez;
        double dev = fabs(sqrt(pow_(px - cx, 2.0) + pow_(py - cy, 2.0) + pow_(pz - cz, 2.0)) - radius);
        if (dev > max_dev) max_dev = dev;
        if (err2 > max_err2) max_err2 = err2;
        if (goal) {
            double gx = px - f->goal[0], gy = py - f->goal[1], gz = pz - f->goal[2];
            if (gx * gx + gy * gy + gz * gz < tol2 && vx * vx + vy * vy + vz * vz < vtol2) {
                settled = 1;
                break;
            }
        } else if (k == n_max && err2 < tol2) {
            double ux = vx - r[3], uy = vy - r[4], uz = vz - r[5];
            settled = ux * ux + uy * uy + uz * uz < vtol2;
        }
        if (k == n_max) break;
        reference(c, f, k + 1, rn);
        memcpy(s, qpos, 7 * sizeof(double));
        memcpy(s + 7, qvel, 6 * sizeof(double));
        control(c, f, s, r, rn, att, att_next, out);
        double* ctrl = d->ctrl;
        ctrl[0] = out[0]; ctrl[1] = out[1]; ctrl[2] = out[2]; ctrl[3] = out[3];
        double total = out[0] + out[1] + out[2] + out[3];
        impulse += total * dt;
        if (total > max_thrust) max_thrust = total;
        for (int i = 0; i < substeps; i++) mj_step(model, d);
        if (d->ncon) collided = 1;
        memcpy(r, rn, sizeof r);
        memcpy(att, att_next, sizeof att);
    }
    mj_kinematics(model, d);
    mj_camlight(model, d);
    f->ticks = k; f->settled = settled; f->max_dev = max_dev; f->max_err2 = max_err2; f->impulse = impulse;
    f->max_thrust = max_thrust; f->collided = collided; f->warnings = warnings(d) - warnings0;
    f->finite = 1.0;
    for (int i = 0; i < model->nq; i++)
        if (!isfinite(d->qpos[i])) f->finite = 0.0;
}
