// The running controller's whole tick: a port of atrias_pin.control.running.RunningController.step
// (and reset) for its supported configuration (mode "run" or "hop", SEA actuators, the closed-form
// torque distribution "kkt", eq. (4) from the full model, a polynomial policy), which stays the
// reference. It drives the other compiled kernels directly (StateEstimatorCore, the two sides'
// StanceCore, SeaLoopCore, SwingPDCore: owned by the Python blocks, which keep them alive) and ports
// the rest line by line: the contact state machines of Fig. 8, the events (energy sample, energy
// offset integral, apex time, stages, role switches, plans), stance control (eqs. 1-4 and the
// distribution), the swing targets of eqs. 6-8 with the policy, the secondary leg and the lateral PD.
//
// Round-off: atan2, hypot, sin and cos come from libm here and from numpy or CPython's math in the
// reference; they differ in the last bit now and then. Nothing differentiates numerically (the
// policy's rates and the virtual-leg targets' derivatives are in closed form), so such a bit stays
// a bit: tests/test_control_running.py holds the two ticks together at a tolerance set by the
// conditioning of the 7 x 7 solves of eq. (4).
#pragma once

#include "control_core.hpp"
#include "estimator_core.hpp"
#include "stance_core.hpp"

#include <array>
#include <cstdint>
#include <vector>

namespace atrias_core
{
  //: Doubles RunningControllerCore::step writes: the 6 commands, then RUN_SIGNALS signals, named in
  //: RUN_SIGNAL_NAMES (the order of RunningController.signals()).
  constexpr int RUN_SIGNALS = 34;
  extern const char * const RUN_SIGNAL_NAMES[RUN_SIGNALS];
  enum RunSignal
  {
    G_TIME = 0, G_ENERGY, G_ENERGY_ERROR, G_ENERGY_OFFSET, G_TARGET_ENERGY, G_STAGE, G_APEX_TIME, G_ALPHA_STAR,
    G_ALPHA, G_PRIMARY, G_STIFFNESS, G_PITCH_ACC, G_ROTATION, G_SATURATED, G_GRF_TARGET_X, G_GRF_TARGET_Y,
    G_SIDES = 16,    // then per side (left, right) G_SIDE_FIELDS numbers:
    G_SIDE_FIELDS = 5, // phase, role, grf_est (2), leg_length
    G_ACTUATORS = 26 // then per SEA (SEA order) tau_star, tau_meas
  };
  enum RunSideSignal { GS_PHASE = 0, GS_ROLE = 1, GS_GRF_EST = 2, GS_LEG_LENGTH = 4 };
  constexpr int RUN_OUT = 6 + RUN_SIGNALS;
  //: Doubles of the last stance output, named in RUN_STANCE_FIELDS (StanceOutput's fields).
  constexpr int RUN_STANCE = 18;
  extern const Field RUN_STANCE_FIELDS[12];
  enum RunStanceOffset
  {
    SO_GRF_SPRING = 0, SO_STIFFNESS = 2, SO_GRF_TARGET = 3, SO_PITCH_ACC = 5, SO_ROTATION = 6, SO_LV = 7,
    SO_LV_RATE = 8, SO_TAU_UNC = 9, SO_TAU = 11, SO_GRF_ACHIEVED = 13, SO_SATURATED = 15, SO_SEG_ACC = 16
  };

  struct RunningConfig
  {
    bool mode_run;       // "run" (else "hop")
    bool start_running;  // start "running" (else "rest")
    int first_primary;   // 0 left, 1 right
    double running_velocity_boom; // running_speed / travel_radius (the flying start's boom rate)
    int boom_yaw_ch;
    std::array<int, N_SEA> motor_ch, segment_ch; // encoder channels of the SEAs' motors and segments
    // contact (Fig. 8)
    double f_touchdown, f_loaded, max_leg_length, escape_time, min_stance_time;
    // energy
    double mass, gravity, target_energy, hop_energy, integral_gain, integral_limit;
    bool height_takeoff_foot;
    // start of "run"
    double running_speed, acceleration, hop_time, speed_tolerance, running_apex_height;
    int switch_strides;
    bool start_energy_system;
    // hop
    double hop_apex_height, hop_desired_speed, placement_gain;
    // stance
    double k0, k_lo, k_hi, energy_gain, energy_sign, rest_length, trunk_kp, trunk_target, trunk_kd,
      trunk_inertia, rotation_limit, friction_angle;
    bool boom_compensation;
    double impact_rest_length;
    double hip_weight, leg_force_weight, torque_limit;
    bool feedforward_desired;
    // swing
    double L_lo, L_hi, phi_lo, phi_hi, f_lo, f_hi, b_lo, b_hi;
    int mirror;              // 0 trunk, 1 vertical, 2 code
    bool retraction_paper;
    double retracted_length, retraction_lo, retraction_hi, retraction_delta, prepare_length,
      prepare_time, min_time_to_apex;
    bool prepare_follow; // swing.prepare_follow == "stance_leg"
    double prepare_clearance, prepare_max_length;
    bool feedback_segment;
    Biquad primary_filter;
    // lateral
    double lat_kp, lat_kd, lat_max, lat_target;
    std::array<int, 2> lateral_ch;
    // geometry
    double ls, foot_radius;
    // policy: p, p' and p'' coefficients (lowest power first), switch time, final angle
    std::vector<double> policy_p, policy_dp, policy_ddp;
    double switch_time, final_angle;
  };

  struct CubicPlan
  {
    bool valid = false;
    double start = 0.0, duration = 0.0;
    double a[2] = {}, b[2] = {}, c[2] = {}, d[2] = {}, p1[2] = {}, v1[2] = {};
    void make(double t0, double T, const double * p0, const double * v0, const double * pe, const double * ve);
    void eval(double t, double * p, double * v, double * acc) const;
  };

  struct ContactMachine
  {
    int phase = 0; // flight 0, touchdown 1, locked 2, rebound 3, unloading 4, takeoff 5
    double entered = 0.0;
    bool has_prev = false;
    double prev = 0.0;
    int event = -1; // this tick's transition: the phase entered, 6 for a scuff, -1 none
    double last_touchdown = 0.0, last_takeoff = 0.0;
    bool in_stance() const { return phase >= 1 && phase <= 4; }
  };

  //: The names of RunningControllerCore::state(), in its order.
  constexpr int RUN_STATE = 19;
  extern const char * const RUN_STATE_NAMES[RUN_STATE];

  class RunningControllerCore
  {
  public:
    RunningControllerCore(const RunningConfig & config, StateEstimatorCore & estimator, StanceCore & left,
                          StanceCore & right, SeaLoopCore & sea, SwingPDCore & swing);
    // RunningController.reset at time t with the 13 encoder positions
    void reset(double t, const double * pos);
    // RunningController.step: out RUN_OUT doubles (commands, signals)
    void step(double t, const double * pos, double * out);
    bool started() const { return started_; }
    int primary() const { return primary_; }
    // the estimator's last output (the Estimate's numbers)
    const std::vector<double> & estimate() const { return est_; }
    // the state for Python's attributes, by name (RUN_STATE_NAMES)
    std::vector<double> state() const;
    // a new polynomial policy (RunningController.policy = ...), from the next tick on
    void set_policy(const std::vector<double> & p, const std::vector<double> & dp,
                    const std::vector<double> & ddp, double switch_time, double final_angle);
    const double * last_stance() const { return has_stance_ ? stance_out_ : nullptr; }
    const ContactMachine & contact(int side) const { return contacts_[side]; }
    const double * signals() const { return signals_; }
    bool has_signals() const { return has_signals_; }

  private:
    RunningConfig c_;
    StateEstimatorCore & est_core_;
    StanceCore * stance_[2];
    SeaLoopCore & sea_;
    SwingPDCore & swing_;
    bool started_ = false;
    int nq_, b_; // the estimate's nq and the offset of its spring torques
    std::vector<double> est_, terms_;
    double pos_[N_ENC] = {};
    double time_ = 0.0;
    ContactMachine contacts_[2];
    int primary_ = 0, stage_ = 1; // stage: 0 stand, 1 hop, 2 accelerate, 3 run
    double start_time_ = 0.0, accelerate_from_ = 0.0, last_takeoff_speed_ = 0.0;
    int strides_at_speed_ = 0;
    double target_energy_ = 0.0, apex_time_ = 0.0, energy_offset_ = 0.0;
    long stance_ticks_ = 0, stiffness_saturated_ = 0, rebounds_ = 0;
    double last_stance_duration_ = 0.2;
    bool has_touchdown_ = false;
    double touchdown_time_ = 0.0;
    double rest_length_ = 0.0; // eq. (1)'s l0 this stance (RunningController._impact_rest_length)
    // TakeoffEnergy
    double energy_ = 0.0, takeoff_time_ = 0.0, energy_apex_ = 0.0, takeoff_vx_ = 0.0, takeoff_vy_ = 0.0,
           takeoff_height_ = 0.0;
    CubicPlan plans_[2], prepare_;
    double fx1_ = 0.0, fx2_ = 0.0, fy1_ = 0.0, fy2_ = 0.0; // the primary angle's low-pass
    bool has_stance_ = false;
    double stance_out_[RUN_STANCE] = {};
    double signals_[RUN_SIGNALS] = {};
    bool has_signals_ = false;

    // the estimate's parts
    double * scal() { return est_.data() + b_ + 4; }
    double * leg(int side) { return scal() + 8 + EST_LEG * side; }
    double * spring() { return est_.data() + b_; }
    void finish_estimate();
    void contact_update(ContactMachine & m, double t, double fy, double L, double Ld);
    void filter_reset(double x) { fx1_ = fx2_ = fy1_ = fy2_ = x; }
    double filter_step(double x);
    double policy(double t) const;
    double policy_rate(double t) const;
    double policy_acceleration(double t) const;
    void alpha(double t_policy, double * a3);
    double desired_speed(double t) const;
    double stage_energy(double t) const;
    void advance_stage(double t, double speed);
    void integrate_energy_offset();
    void leg_rates(int side, const double * a3, double * L3, double * phi3);
    void apex_target(int side, double * out5);
    void plan_to_apex(int side, double t);
    void plan_prepare(int side, double t, CubicPlan & plan);
    double prepare_length() const;
    double primary_swing_targets(int side, double t, double * L3, double * phi3);
    void set_targets(double targets[3][N_SEA], bool * mask, int side, const double * L3, const double * phi3);
    void stance_step(int side, double dE, double * tau2, double * seg_acc2);
    void leg_limits(double L, double phi, double * Lc, double * pc) const;
  };
} // namespace atrias_core
