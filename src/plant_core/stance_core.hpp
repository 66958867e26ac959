// The stance terms of the paper's eq. (4) from the full model: a port of
// atrias_pin.model.stance.StanceKernel.terms (itself atrias_pin.model.stance.stance_terms with its
// constants precomputed), which stays the reference. Pinocchio only in stance_core.cpp.
#pragma once

#include "layout.hpp"

#include <Eigen/Core>

#include <memory>
#include <string>

namespace atrias_core
{
  //: Number of doubles StanceCore::compute writes, named in STANCE_FIELDS (StanceTerms' arrays,
  //: matrices row-major).
  constexpr int STANCE_OUT = 144;
  enum StanceOffset
  {
    ST_M = 0, ST_H = 25, ST_J = 30, ST_JDOT_V = 40, ST_S = 42, ST_Y = 52, ST_YDOT = 57, ST_T = 62,
    ST_TDOT_V = 87, ST_M_P = 92, ST_H_P = 117, ST_S_P = 122, ST_J_P = 132, ST_JDOT_P_V = 142
  };
  constexpr int STANCE_FIELD_COUNT = 14;
  extern const Field STANCE_FIELDS[STANCE_FIELD_COUNT];

  class StanceCore
  {
  public:
    // A: nv x 5 reduction (row-major, nv * 5 numbers); p_index: the five stance joints' velocity
    // indices; s_cols: the velocity indices of the side's front and back thigh; foot, root and
    // counterweight frame / joint ids; cw_weight = -m_cw g (used when cw); R the travel radius, ls
    // the segment length; i_front, i_back, i_pitch configuration indices.
    StanceCore(const std::string & model_text, const double * A, const int * p_index, const int * s_cols,
               int foot_frame, int root_joint, bool cw, int cw_frame, double cw_weight, double R,
               double ls, int i_front, int i_back, int i_pitch);
    ~StanceCore();
    int nv() const;
    // q, v: nq, nv; out: STANCE_OUT doubles
    void compute(const double * q, const double * v, double * out);

  private:
    struct Impl;
    std::unique_ptr<Impl> impl_;
  };

  //: Number of doubles EstimatorCore::compute writes.
  constexpr int ESTIMATOR_OUT = 18;

  // The kinematics of atrias_pin.control.estimation.StateEstimator._compute: the torso subtree's
  // COM and its velocity (world), and both feet's positions and velocities (LOCAL_WORLD_ALIGNED).
  class EstimatorCore
  {
  public:
    EstimatorCore(const std::string & model_text, int root_joint, int left_foot, int right_foot);
    ~EstimatorCore();
    int nv() const;
    // q, v: nq, nv; out: com (3), vcom (3), left foot (3), its velocity (3), right foot (3), its
    // velocity (3)
    void compute(const double * q, const double * v, double * out);

  private:
    struct Impl;
    std::unique_ptr<Impl> impl_;
  };
} // namespace atrias_core
