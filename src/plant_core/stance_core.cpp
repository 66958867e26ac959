// Eq. (4)'s terms in the stance coordinates y = [x, z, L, gamma, theta]: a port of
// atrias_pin.model.stance.StanceKernel.terms (read that, and stance_terms, first), the same terms from
// fewer passes over the joints (compute's comment says which).
#include "stance_core.hpp"

#include <pinocchio/algorithm/center-of-mass.hpp>
#include <pinocchio/algorithm/crba.hpp>
#include <pinocchio/algorithm/frames.hpp>
#include <pinocchio/algorithm/jacobian.hpp>
#include <pinocchio/algorithm/kinematics.hpp>
#include <pinocchio/algorithm/rnea.hpp>
#include <pinocchio/multibody.hpp>

#include <cmath>

namespace atrias_core
{
  void load_model(pinocchio::Model & model, const std::string & text); // model_io.cpp

  using Mat = Eigen::MatrixXd;
  using Vec = Eigen::VectorXd;
  using Mat5 = Eigen::Matrix<double, 5, 5, Eigen::RowMajor>;
  using Mat25 = Eigen::Matrix<double, 2, 5, Eigen::RowMajor>;
  using Mat52 = Eigen::Matrix<double, 5, 2, Eigen::RowMajor>;
  using Vec5 = Eigen::Matrix<double, 5, 1>;
  using Vec2 = Eigen::Matrix<double, 2, 1>;
  using Vec3 = Eigen::Vector3d;
  using Mat3x = Eigen::Matrix<double, 3, Eigen::Dynamic>;
  using Mat6x = Eigen::Matrix<double, 6, Eigen::Dynamic>;

  struct StanceCore::Impl
  {
    pinocchio::Model model;
    pinocchio::Data data;
    Mat A; // nv x 5
    int p_index[5];
    Mat52 S_p;
    pinocchio::FrameIndex fid, cw_fid;
    pinocchio::JointIndex root;
    bool cw;
    double cw_weight, R, ls;
    int i_front, i_back, i_pitch;
    Vec v_red, nle;
    Mat M_full;
    Eigen::Matrix<double, Eigen::Dynamic, 5> MA; // M A (nv x 5)
    Mat6x J6, Jcw;
    Mat3x Jcom;
  };

  StanceCore::StanceCore(const std::string & model_text, const double * A, const int * p_index,
                         const int * s_cols, int foot_frame, int root_joint, bool cw, int cw_frame,
                         double cw_weight, double R, double ls, int i_front, int i_back, int i_pitch)
  : impl_(new Impl)
  {
    Impl & d = *impl_;
    load_model(d.model, model_text);
    d.data = pinocchio::Data(d.model);
    const int nv = d.model.nv;
    d.A = Eigen::Map<const Eigen::Matrix<double, Eigen::Dynamic, 5, Eigen::RowMajor>>(A, nv, 5);
    for (int k = 0; k < 5; ++k)
      d.p_index[k] = p_index[k];
    for (int r = 0; r < 5; ++r)
      for (int c = 0; c < 2; ++c)
        d.S_p(r, c) = d.A(s_cols[c], r);
    d.fid = static_cast<pinocchio::FrameIndex>(foot_frame);
    d.root = static_cast<pinocchio::JointIndex>(root_joint);
    d.cw = cw;
    d.cw_fid = static_cast<pinocchio::FrameIndex>(cw_frame);
    d.cw_weight = cw_weight;
    d.R = R;
    d.ls = ls;
    d.i_front = i_front;
    d.i_back = i_back;
    d.i_pitch = i_pitch;
    d.v_red = Vec::Zero(nv);
    d.nle = Vec::Zero(nv);
    d.M_full = Mat::Zero(nv, nv);
    d.MA = Eigen::Matrix<double, Eigen::Dynamic, 5>::Zero(nv, 5);
    d.J6 = Mat6x::Zero(6, nv);
    d.Jcw = Mat6x::Zero(6, nv);
    d.Jcom = Mat3x::Zero(3, nv);
  }

  StanceCore::~StanceCore() = default;

  int StanceCore::nv() const
  {
    return impl_->model.nv;
  }

  namespace
  {
    // _sagittal_jacobian: rows (R grad) . (jac[:2] A) and jac[2] A
    Mat25 sagittal_jacobian(double R, const Vec3 & p, const Eigen::Matrix<double, 3, 5> & ja)
    {
      const double px = p[0], py = p[1];
      const double r2 = px * px + py * py;
      Mat25 out;
      out.row(0) = (R * (-py / r2)) * ja.row(0) + (R * (px / r2)) * ja.row(1);
      out.row(1) = ja.row(2);
      return out;
    }

    // _sagittal_acceleration
    Vec2 sagittal_acceleration(double R, const Vec3 & p, const Vec3 & dp, const Vec3 & ddp)
    {
      const double px = p[0], py = p[1];
      const double r2 = px * px + py * py;
      const double gx = -py / r2, gy = px / r2;
      const double r4 = r2 * r2;
      const double hxx = 2.0 * px * py / r4;
      const double hyy = -2.0 * px * py / r4;
      const double hxy = (py * py - px * px) / r4;
      const double vx = dp[0], vy = dp[1];
      const double quad = (vx * hxx + vy * hxy) * vx + (vx * hxy + vy * hyy) * vy;
      return Vec2(R * (gx * ddp[0] + gy * ddp[1] + quad), ddp[2]);
    }
  } // namespace

  void StanceCore::compute(const double * q_in, const double * v_in, double * out)
  {
    Impl & d = *impl_;
    const pinocchio::Model & model = d.model;
    pinocchio::Data & data = d.data;
    const int nv = model.nv;
    Eigen::Map<const Vec> q(q_in, model.nq), v(v_in, nv);
    const Mat & A = d.A;
    Vec5 pdot;
    for (int k = 0; k < 5; ++k)
      pdot[k] = v[d.p_index[k]];
    d.v_red.noalias() = A * pdot;
    const double ls = d.ls, R = d.R;

    // One CRBA and one RNEA, no other pass over the joints: CRBA (the WORLD convention) gives M,
    // the placements and the joint Jacobians (data.J, as computeJointJacobians gives them); the
    // nonlinear effects' RNEA gives the joint velocities and the accelerations at zero joint
    // acceleration with gravity, a_gf = a + X_i (-g) (its root starts at -g), from which the
    // classical accelerations that forwardKinematics(q, v, 0) would give are a = a_gf - R_i^T (-g)
    // (the gravity is a pure linear motion, transported as R_i^T by each joint's oMi).
    data.M.setZero();
    pinocchio::crba(model, data, q, pinocchio::Convention::WORLD);
    d.M_full = data.M;
    d.M_full.triangularView<Eigen::StrictlyLower>() = d.M_full.transpose().triangularView<Eigen::StrictlyLower>();
    d.nle = pinocchio::nonLinearEffects(model, data, q, d.v_red);
    const Vec3 minus_g = -model.gravity.linear();
    data.a[0].setZero();
    for (pinocchio::JointIndex i = 1; i < static_cast<pinocchio::JointIndex>(model.njoints); ++i)
    {
      data.a[i] = data.a_gf[i];
      data.a[i].linear() -= data.oMi[i].rotation().transpose() * minus_g;
    }

    // the foot and the robot COM (torso subtree), world-aligned
    pinocchio::updateFramePlacement(model, data, d.fid);
    const Vec3 foot = data.oMf[d.fid].translation();
    const Vec3 foot_v = pinocchio::getFrameVelocity(model, data, d.fid, pinocchio::LOCAL_WORLD_ALIGNED).linear();
    const Vec3 foot_a =
      pinocchio::getFrameClassicalAcceleration(model, data, d.fid, pinocchio::LOCAL_WORLD_ALIGNED).linear();
    pinocchio::centerOfMass(model, data, pinocchio::ACCELERATION, true);
    const pinocchio::SE3 & oMr = data.oMi[d.root];
    const Vec3 com = oMr.act(data.com[d.root]);
    const Vec3 vcom = oMr.rotation() * data.vcom[d.root];
    const Vec3 acom = oMr.rotation() * data.acom[d.root];
    d.Jcom.setZero();
    pinocchio::jacobianSubtreeCenterOfMass(model, data, d.root, d.Jcom); // overwrites data.com
    d.J6.setZero();
    pinocchio::getFrameJacobian(model, data, d.fid, pinocchio::LOCAL_WORLD_ALIGNED, d.J6);
    if (d.cw)
    {
      d.Jcw.setZero();
      pinocchio::getFrameJacobian(model, data, d.cw_fid, pinocchio::LOCAL_WORLD_ALIGNED, d.Jcw);
      d.nle -= d.Jcw.row(2).transpose() * d.cw_weight;
    }
    // the small products coefficient-wise (lazyProduct), not through Eigen's GEMM path
    d.MA.noalias() = d.M_full.lazyProduct(A);
    const Mat5 M_p = A.transpose().lazyProduct(d.MA);
    const Vec5 h_p = -(A.transpose() * d.nle);
    const Mat52 & S_p = d.S_p;

    const Eigen::Matrix<double, 3, 5> jfa = d.J6.topRows<3>().lazyProduct(A);
    const Mat25 J_p = sagittal_jacobian(R, foot, jfa);
    const Vec2 Jdot_p_v = sagittal_acceleration(R, foot, foot_v, foot_a);
    const Eigen::Matrix<double, 3, 5> jca = d.Jcom.lazyProduct(A);
    const Mat25 J_com = sagittal_jacobian(R, com, jca);
    const Vec2 com_acc = sagittal_acceleration(R, com, vcom, acom);

    const double tf = q[d.i_front], tb = q[d.i_back], theta = q[d.i_pitch];
    const double dtf = pdot[3], dtb = pdot[4];
    const double rho = tb - tf, rho_dot = dtb - dtf;
    const double c_half = std::cos(rho / 2.0);
    const double L = 2.0 * ls * c_half;
    const double gamma = theta + 0.5 * (tf + tb);
    const double dL = ls * std::sin(rho / 2.0);
    Mat5 T = Mat5::Zero();
    T.topRows<2>() = J_com;
    T(2, 3) = dL;
    T(2, 4) = -dL;
    T(3, 2) = 1.0;
    T(3, 3) = 0.5;
    T(3, 4) = 0.5;
    T(4, 2) = 1.0;
    Vec5 Tdot_v;
    Tdot_v << com_acc[0], com_acc[1], -0.5 * ls * c_half * rho_dot * rho_dot, 0.0, 0.0;
    Vec5 y;
    y << R * std::atan2(com[0], -com[1]), com[2], L, gamma, theta;
    const Vec5 ydot = T * pdot;

    // _inverse_T: [[P^-1, -P^-1 Q D^-1], [0, D^-1]]
    const double p00 = J_com(0, 0), p01 = J_com(0, 1), q00 = J_com(0, 2), q01 = J_com(0, 3), q02 = J_com(0, 4);
    const double p10 = J_com(1, 0), p11 = J_com(1, 1), q10 = J_com(1, 2), q11 = J_com(1, 3), q12 = J_com(1, 4);
    const double det = p00 * p11 - p01 * p10;
    const double i00 = p11 / det, i01 = -p01 / det, i10 = -p10 / det, i11 = p00 / det;
    const double k = 0.5 / dL;
    const double w00 = (q01 - q02) * k, w01 = q01 + q02, w02 = q00 - q01 - q02;
    const double w10 = (q11 - q12) * k, w11 = q11 + q12, w12 = q10 - q11 - q12;
    Mat5 Ti;
    Ti << i00, i01, -(i00 * w00 + i01 * w10), -(i00 * w01 + i01 * w11), -(i00 * w02 + i01 * w12),
      i10, i11, -(i10 * w00 + i11 * w10), -(i10 * w01 + i11 * w11), -(i10 * w02 + i11 * w12),
      0.0, 0.0, 0.0, 0.0, 1.0,
      0.0, 0.0, k, 1.0, -1.0,
      0.0, 0.0, -k, 1.0, -1.0;
    Mat5 M = Ti.transpose() * M_p * Ti;
    const Mat5 Ms = 0.5 * (M + M.transpose());
    const Vec5 h = Ti.transpose() * (h_p + M_p * (Ti * Tdot_v));
    const Mat52 S = Ti.transpose() * S_p;
    const Mat25 J = J_p * Ti;
    const Vec2 Jdot_v = Jdot_p_v - J * Tdot_v;

    auto put = [out](int offset, const double * src, int n) {
      for (int i = 0; i < n; ++i)
        out[offset + i] = src[i];
    };
    put(ST_M, Ms.data(), 25);
    put(ST_H, h.data(), 5);
    put(ST_J, J.data(), 10);
    put(ST_JDOT_V, Jdot_v.data(), 2);
    put(ST_S, S.data(), 10);
    put(ST_Y, y.data(), 5);
    put(ST_YDOT, ydot.data(), 5);
    put(ST_T, T.data(), 25);
    put(ST_TDOT_V, Tdot_v.data(), 5);
    put(ST_M_P, M_p.data(), 25);
    put(ST_H_P, h_p.data(), 5);
    put(ST_S_P, S_p.data(), 10);
    put(ST_J_P, J_p.data(), 10);
    put(ST_JDOT_P_V, Jdot_p_v.data(), 2);
  }

  const Field STANCE_FIELDS[STANCE_FIELD_COUNT] = {
    {"M", ST_M, 5, 5},         {"h", ST_H, 5, 0},           {"J", ST_J, 2, 5},     {"Jdot_v", ST_JDOT_V, 2, 0},
    {"S", ST_S, 5, 2},         {"y", ST_Y, 5, 0},           {"ydot", ST_YDOT, 5, 0}, {"T", ST_T, 5, 5},
    {"Tdot_v", ST_TDOT_V, 5, 0}, {"M_p", ST_M_P, 5, 5},     {"h_p", ST_H_P, 5, 0}, {"S_p", ST_S_P, 5, 2},
    {"J_p", ST_J_P, 2, 5},     {"Jdot_p_v", ST_JDOT_P_V, 2, 0}};

  struct EstimatorCore::Impl
  {
    pinocchio::Model model;
    pinocchio::Data data;
    pinocchio::JointIndex root;
    pinocchio::FrameIndex feet[2];
  };

  EstimatorCore::EstimatorCore(const std::string & model_text, int root_joint, int left_foot, int right_foot)
  : impl_(new Impl)
  {
    Impl & d = *impl_;
    load_model(d.model, model_text);
    d.data = pinocchio::Data(d.model);
    d.root = static_cast<pinocchio::JointIndex>(root_joint);
    d.feet[0] = static_cast<pinocchio::FrameIndex>(left_foot);
    d.feet[1] = static_cast<pinocchio::FrameIndex>(right_foot);
  }

  EstimatorCore::~EstimatorCore() = default;

  int EstimatorCore::nv() const
  {
    return impl_->model.nv;
  }

  void EstimatorCore::compute(const double * q_in, const double * v_in, double * out)
  {
    Impl & d = *impl_;
    const pinocchio::Model & model = d.model;
    pinocchio::Data & data = d.data;
    Eigen::Map<const Vec> q(q_in, model.nq), v(v_in, model.nv);
    // pin.centerOfMass(model, data, q, v, True): forward kinematics (q, v) and the subtree COMs
    pinocchio::centerOfMass(model, data, q, v, true);
    const pinocchio::SE3 & oMr = data.oMi[d.root];
    Eigen::Map<Vec3> com(out), vcom(out + 3);
    com = oMr.act(data.com[d.root]);
    vcom = oMr.rotation() * data.vcom[d.root];
    for (int s = 0; s < 2; ++s)
    {
      const pinocchio::FrameIndex fid = d.feet[s];
      Eigen::Map<Vec3> p(out + 6 + 6 * s), pv(out + 9 + 6 * s);
      p = pinocchio::updateFramePlacement(model, data, fid).translation();
      pv = pinocchio::getFrameVelocity(model, data, fid, pinocchio::LOCAL_WORLD_ALIGNED).linear();
    }
  }
} // namespace atrias_core
