// The state estimator's whole tick: a port of atrias_pin.control.estimation.StateEstimator.update
// (and reset) for SEA actuators or commanded torques (not the load observer), which stays the
// reference: the velocity filter on the encoders, the full configuration and velocity, the spring
// torques, the per-leg four-bar quantities, the leg-line and statics GRFs, the COM and feet in the
// sagittal frame (the kinematics through EstimatorCore), the GRF low-passes and the COM velocity's
// moving average. It returns everything in one flat array that the Python estimator unpacks into
// its Estimate.
//
// A tick is two calls: reset / update (velocities, configuration, spring torques, kinematics and
// the three angles about the boom post), then finish (the rest). The output's numbers are named
// in estimate_layout(nq) (EST_SCALAR_FIELDS, EST_LEG_FIELDS: the Estimate's and LegEstimate's
// attribute names), the only description of where each lies.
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
  //: The estimate's numbers after the spring torques (offsets from there), then per leg (offsets
  //: from the leg's start, EST_LEG numbers each, left then right), named in EST_SCALAR_FIELDS and
  //: EST_LEG_FIELDS.
  enum EstScalar
  {
    E_PITCH = 0, E_PITCH_RATE = 1, E_COM = 2, E_COM_VELOCITY = 4, E_COM_VELOCITY_AVERAGE = 6, E_LEGS = 8
  };
  enum EstLeg
  {
    L_THETA_FRONT = 0, L_THETA_BACK, L_LENGTH, L_ANGLE, L_ANGLE_GLOBAL, L_SPLAY, L_LENGTH_RATE, L_ANGLE_RATE,
    L_SPRING_FRONT, L_SPRING_BACK, L_FORCE, L_HIP_TORQUE, L_LEVER, L_GRF = 13, L_GRF_FILTERED = 15,
    L_GRF_STATICS = 17, L_FOOT = 19, L_FOOT_VELOCITY = 21, L_FOOT_CONTACT = 23, L_COM_OFFSET = 25, EST_LEG = 27
  };
  extern const Field EST_SCALAR_FIELDS[5];
  extern const Field EST_LEG_FIELDS[20];
  //: The output's last numbers: x and -y of the COM, the left and the right foot (the arguments
  //: of their angles about the boom post, 3 + 3), then those angles (3).
  constexpr int EST_AUX = 9;
  //: The named fields of the whole output for nq (velocities, q, v, spring torques, the scalars,
  //: then "left.<field>" and "right.<field>"): the layout bound as StateEstimatorCore.layout.
  struct NamedField
  {
    std::string name;
    int offset, size;
  };
  std::vector<NamedField> estimate_layout(int nq);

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
    // The tick's second part, on the same out
    void finish(double * out);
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
    void derive(double * out);
  };
} // namespace atrias_core
