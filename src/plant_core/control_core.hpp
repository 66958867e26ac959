// Per-tick kernels of the running controller that need no model: the SEA torque loop of eq. (5)
// (a port of atrias_pin.control.sea.SeaTorqueLoop.step) and the swing position PD of Fig. 6 (a port
// of atrias_pin.control.swing.SwingPD.step). The Python classes stay the reference; the two agree
// to round-off (1e-10 asserted, tests/test_control_sea.py and tests/test_control_swing.py). No
// Pinocchio, no Eigen here.
#pragma once

#include "layout.hpp"

#include <array>
#include <vector>

namespace atrias_core
{
  //: The four SEAs (SEA order: left_front, left_back, right_front, right_back).
  constexpr int N_SEA = 4;
  //: Number of doubles SeaLoopCore::step writes, named in SEA_LOOP_FIELDS (SeaTorqueLoop.last: 4
  //: each).
  constexpr int SEA_LOOP_OUT = 24;
  enum SeaLoopOffset { SEA_COMMAND = 0, SEA_KP = 4, SEA_KD = 8, SEA_RATE_M = 12, SEA_RATE_D = 16, SEA_LOAD_ACC = 20 };
  extern const Field SEA_LOOP_FIELDS[6];

  // The coefficients of a two-pole section: b0, b1, b2, a1, a2 (a0 = 1), as the Python filters
  // hold them (LowPass._coef; Notch.b and Notch.a[1:]).
  struct Biquad
  {
    double b0, b1, b2, a1, a2;
    // one sample of LowPass (direct form I): y = b0 u + b1 u1 + b2 u2 - a1 y1 - a2 y2, then shift
    double step(double u, double & u1, double & u2, double & y1, double & y2) const
    {
      const double y = b0 * u + b1 * u1 + b2 * u2 - a1 * y1 - a2 * y2;
      u2 = u1;
      u1 = u;
      y2 = y1;
      y1 = y;
      return y;
    }
  };

  struct SeaLoopConfig
  {
    double dt;
    double torque_limit;
    bool logistic;          // schedule "logistic" (else "table")
    bool schedule_measured; // schedule_on "measured" (else "desired")
    double torque_threshold, kp_max, kd_min, kd_max;
    std::vector<double> nodes, table_kp, table_kd; // strictly increasing nodes, >= 2
    double feedforward;                            // feedforward_gain * motor_inertia
    std::array<double, N_SEA> friction_a, friction_k;
    bool notch_when_unloaded;
    Biquad rate; // the torque-rate low-pass (LowPass, direct form I)
    Biquad notch; // the notch (Notch, direct form II transposed)
  };

  class SeaLoopCore
  {
  public:
    explicit SeaLoopCore(const SeaLoopConfig & config);
    // SeaTorqueLoop.reset: previous torques (desired, measured), the rate filters at rest and the
    // notch at steady state on ``desired``
    void reset(const double * desired, const double * measured);
    bool started() const { return started_; }
    // SeaTorqueLoop.step; load_acceleration and desired_rate may be null (None); out: SEA_LOOP_OUT
    void step(const double * desired, const double * measured, const double * motor_velocity,
              const double * load_acceleration, const double * desired_rate, double * out);

  private:
    SeaLoopConfig c_;
    bool started_ = false;
    double d_prev_[N_SEA] = {}, m_prev_[N_SEA] = {};
    // rate filters: inputs x1, x2 and outputs y1, y2 per SEA (measured, desired)
    double rm_x1_[N_SEA] = {}, rm_x2_[N_SEA] = {}, rm_y1_[N_SEA] = {}, rm_y2_[N_SEA] = {};
    double rd_x1_[N_SEA] = {}, rd_x2_[N_SEA] = {}, rd_y1_[N_SEA] = {}, rd_y2_[N_SEA] = {};
    double n_s1_[N_SEA] = {}, n_s2_[N_SEA] = {};
    double interp(double x, const std::vector<double> & fp) const;
  };

  struct SwingPDConfig
  {
    bool ideal;                       // ideal torque sources: the reference model, no friction
    double kp, kd, feedforward_inertia; // the PD's gains and feed-forward inertia
    std::array<double, N_SEA> friction_a, friction_b;
    double torque_limit;
    Biquad notch;
    double ref_kp, ref_kd, ref_inertia, dt; // the reference model (ideal only): sw.kp, sw.kd, I_r
  };

  class SwingPDCore
  {
  public:
    explicit SwingPDCore(const SwingPDConfig & config);
    // SwingPD.reset: every SEA restarts its notch (and reference) when next active
    void reset();
    // SwingPD.step: targets, rates, accelerations, measured angles and rates (4 each); active: 4
    // flags or null (all active); reference: the ideal sources' reference model (angle row, rate
    // row: 8 doubles, updated in place; null when not ideal); out: the 4 commands
    void step(const double * target, const double * target_rate, const double * target_acceleration,
              const double * angle, const double * rate, const bool * active, double * reference,
              double * out);
    bool was_active(int i) const { return was_active_[i]; }

  private:
    SwingPDConfig c_;
    bool was_active_[N_SEA] = {false, false, false, false};
    double s1_[N_SEA] = {}, s2_[N_SEA] = {};
  };
} // namespace atrias_core
