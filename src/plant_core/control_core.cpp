// The SEA torque loop (eq. 5) and the swing position PD (Fig. 6): line-by-line ports of
// atrias_pin.control.sea.SeaTorqueLoop.step and atrias_pin.control.swing.SwingPD.step (read those
// first). Python's min / max are written out as the comparisons Python makes, so that a NaN
// passes through the same way.
#include "control_core.hpp"
#include "py_numerics.hpp"

#include <cmath>
#include <stdexcept>

namespace atrias_core
{

  // ------------------------------------------------------------------------------ SEA loop
  SeaLoopCore::SeaLoopCore(const SeaLoopConfig & config)
  : c_(config)
  {
    const size_t n = c_.nodes.size();
    if (n < 2 || c_.table_kp.size() != n || c_.table_kd.size() != n)
      throw std::invalid_argument("SeaLoopCore: the three tables must have the same length >= 2");
    for (size_t i = 1; i < n; ++i)
      if (!(c_.nodes[i] > c_.nodes[i - 1]))
        throw std::invalid_argument("SeaLoopCore: table torques must be strictly increasing");
    if (!(c_.dt > 0.0))
      throw std::invalid_argument("SeaLoopCore: dt must be > 0");
  }

  void SeaLoopCore::reset(const double * desired, const double * measured)
  {
    const Biquad & nt = c_.notch;
    for (int i = 0; i < N_SEA; ++i)
    {
      d_prev_[i] = desired[i];
      m_prev_[i] = measured[i];
      rm_x1_[i] = rm_x2_[i] = rm_y1_[i] = rm_y2_[i] = 0.0;
      rd_x1_[i] = rd_x2_[i] = rd_y1_[i] = rd_y2_[i] = 0.0;
      // Notch.reset: the transposed form's steady state y = x = desired
      n_s2_[i] = (nt.b2 - nt.a2) * desired[i];
      n_s1_[i] = (nt.b1 - nt.a1) * desired[i] + n_s2_[i];
    }
    started_ = true;
  }

  // numpy.interp(x, nodes, fp) for one x (its compiled loop: the end values outside, the node's
  // value on a node, else slope (x - x_j) + y_j, with the fallbacks numpy takes on a NaN)
  double SeaLoopCore::interp(double x, const std::vector<double> & fp) const
  {
    const std::vector<double> & xp = c_.nodes;
    const size_t n = xp.size();
    if (std::isnan(x))
      return x;
    if (x < xp[0])
      return fp[0];
    if (x > xp[n - 1])
      return fp[n - 1];
    size_t j = 0;
    while (j + 1 < n && xp[j + 1] <= x)
      ++j;
    if (j == n - 1 || xp[j] == x)
      return fp[j];
    const double slope = (fp[j + 1] - fp[j]) / (xp[j + 1] - xp[j]);
    double r = slope * (x - xp[j]) + fp[j];
    if (std::isnan(r))
    {
      r = slope * (x - xp[j + 1]) + fp[j + 1];
      if (std::isnan(r) && fp[j] == fp[j + 1])
        r = fp[j];
    }
    return r;
  }

  const Field SEA_LOOP_FIELDS[6] = {{"command", SEA_COMMAND, 4, 0},      {"kp", SEA_KP, 4, 0},
                                    {"kd", SEA_KD, 4, 0},                {"rate_measured", SEA_RATE_M, 4, 0},
                                    {"rate_desired", SEA_RATE_D, 4, 0}, {"load_acceleration", SEA_LOAD_ACC, 4, 0}};

  void SeaLoopCore::step(const double * desired, const double * measured, const double * motor_velocity,
                         const double * load_acceleration, const double * desired_rate, double * out)
  {
    if (!started_)
      reset(desired, measured);
    double * command = out + SEA_COMMAND;
    double * kp = out + SEA_KP;
    double * kd = out + SEA_KD;
    double * rate_m = out + SEA_RATE_M;
    double * rate_d = out + SEA_RATE_D;
    double * load_acc = out + SEA_LOAD_ACC;
    const double inv = 1.0 / c_.dt;
    const Biquad & lp = c_.rate;
    for (int i = 0; i < N_SEA; ++i)
    {
      // the LowPass on the backward differences
      const double xm = (measured[i] - m_prev_[i]) * inv;
      rate_m[i] = lp.step(xm, rm_x1_[i], rm_x2_[i], rm_y1_[i], rm_y2_[i]);
      if (desired_rate == nullptr)
      {
        const double xd = (desired[i] - d_prev_[i]) * inv;
        rate_d[i] = lp.step(xd, rd_x1_[i], rd_x2_[i], rd_y1_[i], rd_y2_[i]);
      }
      else
        rate_d[i] = desired_rate[i];
      d_prev_[i] = desired[i];
      m_prev_[i] = measured[i];
    }
    const double thr = c_.torque_threshold;
    const double kd_span = c_.kd_max - c_.kd_min;
    const Biquad & nt = c_.notch;
    const double lim = c_.torque_limit;
    for (int i = 0; i < N_SEA; ++i)
    {
      const double load = c_.schedule_measured ? measured[i] : desired[i];
      if (c_.logistic)
      {
        const double s = 1.0 / (1.0 + std::exp(py_min(thr - std::fabs(load), 700.0)));
        kp[i] = c_.kp_max * s;
        kd[i] = c_.kd_min + kd_span * s;
      }
      else
      {
        const double m = std::fabs(load);
        kp[i] = interp(m, c_.table_kp);
        kd[i] = np_maximum(interp(m, c_.table_kd), c_.kd_min);
      }
      const double d = desired[i], m = measured[i];
      double u = d + kp[i] * (d - m) + kd[i] * (rate_d[i] - rate_m[i])
                 + c_.friction_a[i] * std::tanh(c_.friction_k[i] * motor_velocity[i]);
      if (load_acceleration != nullptr)
      {
        u = u + c_.feedforward * load_acceleration[i];
        load_acc[i] = load_acceleration[i];
      }
      else
        load_acc[i] = 0.0;
      // the notch runs every tick (its state ready when the leg unloads)
      const double y = nt.b0 * u + n_s1_[i];
      n_s1_[i] = nt.b1 * u - nt.a1 * y + n_s2_[i];
      n_s2_[i] = nt.b2 * u - nt.a2 * y;
      const double x = c_.notch_when_unloaded ? (std::fabs(m) < thr ? y : u) : y;
      command[i] = py_min(py_max(x, -lim), lim);
    }
  }

  // ------------------------------------------------------------------------------ swing PD
  SwingPDCore::SwingPDCore(const SwingPDConfig & config)
  : c_(config)
  {
    if (c_.ideal && !(c_.ref_inertia > 0.0 && c_.dt > 0.0))
      throw std::invalid_argument("SwingPDCore: the reference model needs an inertia and a dt > 0");
  }

  void SwingPDCore::reset()
  {
    for (int i = 0; i < N_SEA; ++i)
      was_active_[i] = false;
  }

  void SwingPDCore::step(const double * target, const double * target_rate, const double * target_acceleration,
                         const double * angle, const double * rate, const bool * active, double * reference,
                         double * out)
  {
    double t[N_SEA], td[N_SEA], tdd[N_SEA];
    if (c_.ideal)
    {
      if (reference == nullptr)
        throw std::invalid_argument("SwingPDCore: ideal sources need the reference model's state");
      // SwingPD._reference: one semi-implicit Euler step of the reference model
      double * x = reference;
      double * xd = reference + N_SEA;
      for (int i = 0; i < N_SEA; ++i)
      {
        if ((active == nullptr || active[i]) && !was_active_[i])
        {
          x[i] = angle[i];
          xd[i] = rate[i];
        }
        const double xdd =
          target_acceleration[i] + (c_.ref_kp * (target[i] - x[i]) + c_.ref_kd * (target_rate[i] - xd[i])) / c_.ref_inertia;
        xd[i] = xd[i] + c_.dt * xdd;
        x[i] = x[i] + c_.dt * xd[i];
        t[i] = x[i];
        td[i] = xd[i];
        tdd[i] = xdd;
      }
    }
    else
      for (int i = 0; i < N_SEA; ++i)
      {
        t[i] = target[i];
        td[i] = target_rate[i];
        tdd[i] = target_acceleration[i];
      }
    const Biquad & nt = c_.notch;
    const double lim = c_.torque_limit;
    for (int i = 0; i < N_SEA; ++i)
    {
      // SwingPD.raw
      double u = c_.kp * (t[i] - angle[i]) + c_.kd * (td[i] - rate[i]) + c_.feedforward_inertia * tdd[i];
      if (c_.ideal)
        u = u + 0.0;
      else
        u = u + (c_.friction_a[i] * np_sign(td[i]) + c_.friction_b[i]);
      const bool act = active == nullptr || active[i];
      out[i] = 0.0;
      if (act)
      {
        if (!was_active_[i])
        {
          s2_[i] = (nt.b2 - nt.a2) * u;
          s1_[i] = (nt.b1 - nt.a1) * u + s2_[i];
        }
        const double y = nt.b0 * u + s1_[i];
        s1_[i] = nt.b1 * u - nt.a1 * y + s2_[i];
        s2_[i] = nt.b2 * u - nt.a2 * y;
        out[i] = py_min(py_max(y, -lim), lim);
      }
      was_active_[i] = act;
    }
  }
} // namespace atrias_core
