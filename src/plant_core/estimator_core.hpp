// The state estimator's whole tick: a port of atrias_pin.control.estimation.StateEstimator.update
// (and reset) for SEA actuators or commanded torques (not the load observer), which stays the
// reference: the velocity filter on the encoders, the full configuration and velocity, the spring
// torques, the per-leg four-bar quantities, the leg-line and statics GRFs, the COM and feet in the
// sagittal frame (the kinematics through EstimatorCore), the GRF low-passes and the COM velocity's
// moving average. It returns everything in one flat array that the Python estimator unpacks into
// its Estimate.
//
// A tick is two calls: reset / update (velocities, configuration, spring torques, kinematics, and
// the arguments of the three boom angles), then finish (the rest). Between them the caller may
// replace the three angles atan2(x, -y) and gives the three norms hypot(x, y): the reference
// takes them from numpy.arctan2 and math.hypot, which differ from libm's in the last bit now and
// then, and the controller's finite differences amplify such a bit far past 1e-9 N m.
#pragma once

#include "control_core.hpp"
#include "stance_core.hpp"

#include <array>
#include <string>
#include <vector>

namespace atrias_core
{
  //: Encoder channels (atrias_pin.interface.ENCODER_CHANNELS).
  constexpr int N_ENC = 13;
  //: Numbers per leg in the output: theta_front, theta_back, leg_length, leg_angle,
  //: leg_angle_global, splay, leg_length_rate, leg_angle_rate, spring_torque_front,
  //: spring_torque_back, leg_force, hip_torque, lever, then the pairs grf, grf_filtered,
  //: grf_statics, foot, foot_velocity, foot_contact, com_offset.
  constexpr int EST_LEG = 27;
  //: The output's last numbers: x and -y of the COM, the left and the right foot (the arguments
  //: of their angles about the boom post, 3 + 3), then those angles (3).
  constexpr int EST_AUX = 9;

  struct StateEstimatorConfig
  {
    std::vector<double> A; // nq x 13 (row-major): q = A pos[perm], v = A vel[perm]
    std::array<int, N_ENC> perm;
    std::array<int, N_SEA> motor_ch, segment_ch;
    std::array<int, 2> leg_front, leg_back, leg_sea; // per side: channels and the front SEA's index
    int pitch_ch;
    std::array<double, N_SEA> k_sea;
    double R, ls, foot_radius, dt;
    Biquad velocity, grf; // LowPass._coef of the velocity and GRF filters
    int samples;          // the moving average's window
  };

  class StateEstimatorCore
  {
  public:
    StateEstimatorCore(const std::string & model_text, int root_joint, int left_foot, int right_foot,
                       const StateEstimatorConfig & config);
    int nq() const;
    // Doubles written by reset / update and finish: velocities (13), q (nq), v (nv), spring
    // torques (4), torso pitch and rate, com (2), com velocity (2), its average (2), then per side
    // EST_LEG, then EST_AUX.
    int out_size() const;
    // StateEstimator.reset, first part: filters at steady state at the encoder velocities
    // ``vel``; torques: the four segment torques when commanded (null: the springs, k_sea (motor -
    // segment))
    void reset(const double * pos, const double * vel, const double * torques, double * out);
    // StateEstimator.update, first part
    void update(const double * pos, const double * torques, double * out);
    // The tick's second part, on the same out; norms: hypot(x, y) of the COM, left and right foot
    void finish(double * out, const double * norms);
    bool started() const { return started_; }

  private:
    EstimatorCore kin_;
    StateEstimatorConfig c_;
    int nq_;
    bool started_ = false;
    enum { PENDING_NONE, PENDING_RESET, PENDING_UPDATE } pending_ = PENDING_NONE;
    bool have_angle_ = false;
    double com_angle_ = 0.0;
    double prev_[N_ENC] = {};
    double vx1_[N_ENC] = {}, vx2_[N_ENC] = {}, vy1_[N_ENC] = {}, vy2_[N_ENC] = {};
    double gx1_[2][2] = {}, gx2_[2][2] = {}, gy1_[2][2] = {}, gy2_[2][2] = {};
    std::vector<double> ring_; // samples x 2
    int index_ = 0;
    double total_[2] = {};
    std::vector<double> q_, v_, kin_out_;
    // StateEstimator._compute into out (velocities already in out[0:13]): up to the kinematics,
    // then the rest (pos: this tick's positions, kept in prev_)
    void kinematics(const double * pos, const double * vel, const double * torques, double * out);
    void derive(double * out, const double * norms);
  };
} // namespace atrias_core
