/* The motors: their firmware, compiled, and the control loop that steps the model. */
#include "runtime.h"

/* The X-series firmware's loops, compiled: a line-by-line transcription of
 * archimede_driver.motor_model.MotorBank.torque (every operating mode, the velocity-based profile,
 * feedforward, the PWM and current caps, the integrators' anti-windup), so the closed loop and the
 * offline runs step the motors without Python in the loop. test_sim_model_motors.py holds it equal
 * to MotorBank over random register settings. The firmware works on the SHAFT; the model's joint is
 * joint = direction * shaft + offset (mirrored motors, steering offsets), applied in am_run. Each
 * motor has its own model's figures and control-table units (steer and drive motors may differ). */
#define AM_MODE_CURRENT 0
#define AM_MODE_VELOCITY 1
#define AM_MODE_POSITION 3
#define AM_MODE_EXTENDED_POSITION 4
#define AM_MODE_CURRENT_BASED_POSITION 5
#define AM_MODE_PWM 16

static double clipd(double x, double bound) { return fmin(fmax(x, -bound), bound); }
static double signd(double x) { return (double)((x > 0.0) - (x < 0.0)); }

/* MotorBank._advance_profile for motor k. */
static void motor_profile(am_motors *m, int k, int is_pos, int is_vel, double dt)
{
    double vmax = m->profile_velocity[k] > 0.0 ? m->profile_velocity[k] : INFINITY;
    vmax = fmin(vmax, m->velocity_limit[k]);
    double amax = m->profile_acceleration[k] > 0.0 ? m->profile_acceleration[k] : INFINITY;
    double v_prev = m->velocity_trajectory[k];
    int unlimited = m->profile_velocity[k] <= 0.0;
    double err = m->goal_position[k] - m->position_trajectory[k];
    double a_dt = (isfinite(amax) ? amax : 0.0) * dt;
    double braking = INFINITY;
    if (isfinite(amax) && a_dt > 0.0) braking = (sqrt(0.25 + 2.0 * fabs(err) / (a_dt * dt)) - 0.5) * a_dt;
    double v_want = signd(err) * fmin(fmin(vmax, braking), fabs(err) / dt);
    double v_new = v_prev + clipd(v_want - v_prev, amax * dt);
    double p_new = m->position_trajectory[k] + v_new * dt;
    int overshoot = signd(m->goal_position[k] - p_new) == -signd(err);
    if (overshoot || err == 0.0 || unlimited) { p_new = m->goal_position[k]; v_new = 0.0; }
    double goal_v = clipd(m->goal_velocity[k], m->velocity_limit[k]);
    double v_vel = v_prev + clipd(goal_v - v_prev, amax * dt);
    if (is_pos) m->position_trajectory[k] = p_new;
    m->velocity_trajectory[k] = is_pos ? v_new : (is_vel ? v_vel : 0.0);
    m->accel_trajectory[k] = (m->velocity_trajectory[k] - v_prev) / dt;
}

/* One firmware tick of every motor at shaft positions pos and velocities vel: MotorBank.torque.
 * Leaves the PWM duty, torque cap and current in m (zero for a motor with torque off). */
void am_motor_duty(am_motors *m, const double *pos, const double *vel, double dt)
{
    const double cp = m->control_period;
    for (int k = 0; k < NMOTOR; k++) {
        /* this motor's model: its DC motor's line and its control table's units */
        const double kt = m->stall_torque[k] / m->stall_current[k], tick = m->rad_per_tick[k];
        const double vu = m->rad_s_per_unit[k], pwm = m->duty_per_pwm[k];
        int mode = m->mode[k], active = m->enabled[k] != 0;
        int changed = mode != m->last_mode[k];
        m->last_mode[k] = mode;
        if (active && (!m->was_active[k] || changed)) {
            m->position_trajectory[k] = pos[k];
            m->velocity_trajectory[k] = vel[k];
            m->integral[k] = 0.0;
        }
        m->was_active[k] = active;
        int is_pos = mode == AM_MODE_POSITION || mode == AM_MODE_EXTENDED_POSITION
                     || mode == AM_MODE_CURRENT_BASED_POSITION;
        int is_vel = mode == AM_MODE_VELOCITY;
        motor_profile(m, k, is_pos, is_vel, dt);
        double e_ticks = (m->position_trajectory[k] - pos[k]) / tick;
        double de_ticks = (m->velocity_trajectory[k] - vel[k]) / tick * cp;
        if (is_pos && active) m->integral[k] = m->integral[k] + m->pos_i[k] / 65536.0 * e_ticks * (dt / cp);
        double v_traj_units = m->velocity_trajectory[k] / vu;
        double pos_pwm = m->pos_p[k] / 128.0 * e_ticks + m->integral[k] + m->pos_d[k] / 16.0 * de_ticks
                         + m->ff1[k] / 4.0 * v_traj_units * cp
                         + m->ff2[k] / 4.0 * m->accel_trajectory[k] / vu * (cp * cp);
        double e_vel = (m->velocity_trajectory[k] - vel[k]) / vu;
        if (is_vel && active) m->integral[k] = m->integral[k] + m->vel_i[k] / 65536.0 * e_vel * (dt / cp);
        double vel_pwm = m->vel_p[k] / 128.0 * e_vel + m->integral[k];
        double duty = 0.0;
        if (is_pos) duty = pos_pwm * pwm;
        if (is_vel) duty = vel_pwm * pwm;
        if (mode == AM_MODE_CURRENT) duty = m->goal_current[k] / m->stall_current[k] + vel[k] / m->no_load_speed[k];
        if (mode == AM_MODE_PWM) duty = m->goal_duty[k];
        double cap = fmin(fabs(m->goal_duty[k]), 1.0);
        int saturated = fabs(duty) > cap;
        duty = clipd(duty, cap);
        if (saturated) m->integral[k] = clipd(m->integral[k], cap / pwm);
        int current_mode = mode == AM_MODE_CURRENT || mode == AM_MODE_CURRENT_BASED_POSITION;
        double amp_cap = current_mode ? fmin(m->current_limit[k], fabs(m->goal_current[k]))
                                      : m->current_limit[k];
        double tau_cap = amp_cap * kt;
        double tau = clipd(m->stall_torque[k] * (duty - vel[k] / m->no_load_speed[k]), tau_cap);
        if (!active) tau = 0.0;
        m->duty[k] = active ? duty : 0.0;
        m->torque_cap[k] = active ? tau_cap : 0.0;
        m->current[k] = tau / kt;
    }
}

/* n control periods of the motor loop: each period one firmware tick on the shafts (from the joints:
 * shaft = direction * (joint - offset)), its duty held (with the direction's sign) while `step`, one
 * of the integrators' period entries (integrators.c), integrates the period with the settings in c.
 * Stores the state after every period in out (n x NX) and the contact count in contacts, unless they
 * are NULL (the closed loop only needs the last state). Returns the number of periods completed; x
 * holds the state after them. */
int am_run(am_sim *s, am_motors *m, double *x, double t0, int n, double period, am_period_fn step,
           const am_solver *c, double *out, double *contacts)
{
    double pos[NMOTOR], vel[NMOTOR];
    for (int k = 0; k < n; k++) {
        double t = t0 + k * period;
        for (int j = 0; j < NMOTOR; j++) {
            pos[j] = m->direction[j] * (x[15 + j] - m->offset[j]);
            vel[j] = m->direction[j] * x[NDOF + 15 + j];
        }
        am_motor_duty(m, pos, vel, period);
        for (int j = 0; j < NMOTOR; j++) {
            s->duty[j] = m->direction[j] * m->duty[j];
            s->tau_cap[j] = m->torque_cap[j];
        }
        int ok = step(s, x, t, t + period, c);
        if (!ok) return k;
        for (int i = 0; i < NX; i++) if (!isfinite(x[i])) return k;
        if (out) memcpy(out + (long)k * NX, x, NX * sizeof(double));
        if (contacts) contacts[k] = s->n_contacts;
    }
    return n;
}
