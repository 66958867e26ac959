// One plant step: a line-by-line port of atrias_pin.sim.plant.Plant.step (read that first: the
// comments here only point at the Python lines they mirror).
#include "plant_core.hpp"

#include <pinocchio/algorithm/crba.hpp>
#include <pinocchio/algorithm/frames.hpp>
#include <pinocchio/algorithm/rnea-derivatives.hpp>
#include <pinocchio/algorithm/rnea.hpp>
#include <pinocchio/multibody.hpp>

#include <Eigen/LU>

#include <cmath>

namespace atrias_core
{
  // defined in model_io.cpp (the only translation unit with Pinocchio's serialization)
  void load_model(pinocchio::Model & model, const std::string & text);

  using Mat3x = Eigen::Matrix<double, 3, Eigen::Dynamic>;
  using Mat6x = Eigen::Matrix<double, 6, Eigen::Dynamic>;
  using RowMat = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
  using ConstRef = Eigen::Ref<const Eigen::VectorXd>;

  struct PlantCore::Dynamics
  {
    pinocchio::Model model;
    pinocchio::Data data;
    Vec qe, qp, vp, zero, f, q_std, v_std, tau, rhs, dv, dvp, vp_new, dq_share, dv_share;
    Mat lhs, Ks, lhs_r, T;
    Mat3x G;
    Vec c, proj, Kfv;
    Mat sea_lhs, sea_Ks; // the SEA's constant part of the step matrix, for sea_dt and sea_mid
    double sea_dt = -1.0;
    bool sea_mid = false;
    Mat6x J6;
    Mat3x Jw[2], Jc[2];
    Vec3 vc[2];
    ContactForce cf[2];
    Eigen::PartialPivLU<Mat> lu;
    // SEA per step
    double i_cmd[6], i_end[6], i_avg[6], v_avg[6], di[6];
  };

  PlantCore::PlantCore(const std::string & model_text)
  : dyn_(new Dynamics)
  {
    load_model(dyn_->model, model_text);
    dyn_->data = pinocchio::Data(dyn_->model);
    const int nv = dyn_->model.nv;
    dyn_->zero = Vec::Zero(nv);
    dyn_->J6 = Mat6x::Zero(6, nv);
    if (dyn_->model.existJointName("boom_yaw"))
      yaw_q = dyn_->model.joints[dyn_->model.getJointId("boom_yaw")].idx_q();
  }

  PlantCore::~PlantCore() = default;

  int PlantCore::nv() const
  {
    return dyn_->model.nv;
  }
  int PlantCore::nq() const
  {
    return dyn_->model.nq;
  }

  void PlantCore::prepare_projection()
  {
    A_rows_.assign(static_cast<size_t>(A.rows()), {});
    Ap_rows_.assign(static_cast<size_t>(Ap.rows()), {});
    for (int a = 0; a < Ap.rows(); ++a)
      for (int j = 0; j < Ap.cols(); ++j)
      {
        if (A(a, j) != 0.0)
          A_rows_[static_cast<size_t>(a)].emplace_back(j, A(a, j));
        if (Ap(a, j) != 0.0)
          Ap_rows_[static_cast<size_t>(a)].emplace_back(j, Ap(a, j));
      }
    reset_caches();
    ap_cols_.assign(static_cast<size_t>(Ap.cols()), {});
    for (int j = 0; j < Ap.cols(); ++j)
      for (int a = 0; a < Ap.rows(); ++a)
        if (Ap(a, j) != 0.0)
          ap_cols_[static_cast<size_t>(j)].emplace_back(a, Ap(a, j));
  }

  void PlantCore::reset_caches()
  {
    dyn_->sea_dt = -1.0;
  }

  void PlantCore::lift(const Rows & rows, const Vec & x, Vec & out) const
  {
    out.resize(static_cast<long>(rows.size()));
    for (size_t a = 0; a < rows.size(); ++a)
    {
      double sum = 0.0;
      for (const auto & [j, w] : rows[a])
        sum += w * x[j];
      out[static_cast<long>(a)] = sum;
    }
  }

  void PlantCore::project(const Mat & X, Mat & out) const
  {
    const long n = Ap.cols(), nv = Ap.rows();
    Mat & T = dyn_->T; // X Ap
    T.setZero(nv, n);
    for (long j = 0; j < n; ++j)
      for (const auto & [b, w] : ap_cols_[static_cast<size_t>(j)])
        T.col(j) += w * X.col(b);
    out.setZero(n, n);
    for (long i = 0; i < n; ++i)
      for (const auto & [a, w] : ap_cols_[static_cast<size_t>(i)])
        out.row(i) += w * T.row(a);
  }

  void PlantCore::project(const Vec & x, Vec & out) const
  {
    const long n = Ap.cols();
    out.setZero(n);
    for (long i = 0; i < n; ++i)
      for (const auto & [a, w] : ap_cols_[static_cast<size_t>(i)])
        out[i] += w * x[a];
  }

  // Plant._stops
  void PlantCore::stops(
    const Vec & qi, const Vec & vi, Vec & tau, Vec & kd, Vec & dd, Vec & pen) const
  {
    const Vec c = stop_rows * qi;
    const Vec cd = stop_rows * vi;
    const long m = c.size();
    tau = Vec::Zero(m);
    kd = Vec::Zero(m);
    dd = Vec::Zero(m);
    pen = Vec::Zero(m);
    const double k = stop_stiffness, vmax = stop_vmax;
    for (int pass = 0; pass < 2; ++pass)
    {
      const double sign = pass == 0 ? 1.0 : -1.0;
      const Vec & bound = pass == 0 ? stop_lower : stop_upper;
      for (long j = 0; j < m; ++j)
      {
        const double d = sign * (bound[j] - c[j]);
        if (!(d > 0))
          continue;
        const double ddot = -sign * cd[j];
        const double t = k * d * (1.0 + ddot / vmax);
        if (t > 0)
        {
          tau[j] += sign * t;
          kd[j] += -k * (1.0 + ddot / vmax);
          dd[j] += -k * d / vmax;
        }
        pen[j] = pen[j] < d ? d : pen[j];
      }
    }
  }

  StepResult PlantCore::step_n(
    double * q, double * v, double & time, FootContact * feet, SeaState sea_state,
    const double * command, int n, double dt, const ExternalForces * external)
  {
    StepResult res;
    if (actuator_kind == ACT_SEA)
    {
      // SeaActuators.forces: a non-finite command raises before anything changes
      for (int k = 0; k < 6; ++k)
        if (!std::isfinite(command[k]))
        {
          res.code = 3;
          return res;
        }
    }
    for (int s = 0; s < n; ++s)
    {
      res = step_once(q, v, time, feet, sea_state, command, dt, external);
      res.steps = s + 1;
      if (res.code != 0)
        return res;
    }
    return res;
  }

  StepResult PlantCore::step_once(
    double * q, double * v, double & time, FootContact * feet, SeaState sea_state,
    const double * command, double dt, const ExternalForces * external)
  {
    Dynamics & d = *dyn_;
    const pinocchio::Model & model = d.model;
    pinocchio::Data & data = d.data;
    const int nv = model.nv;
    const long n = A.cols();
    Eigen::Map<Vec> qi(q, n), vi(v, n);
    const bool mid = midpoint;
    const bool euler = !mid;
    // evaluation point: the half drift (midpoint) or the start of the step (euler)
    const double share = mid ? 0.5 : 0.0;
    if (mid)
      d.qe = qi + (0.5 * dt) * vi;
    else
      d.qe = qi;
    lift(Ap_rows_, d.qe, d.qp); // Ap @ qe
    lift(Ap_rows_, vi, d.vp);
    const double wd = mid ? 0.5 * dt : dt;
    const double wk = mid ? 0.25 * dt * dt : dt * dt;
    // (the arguments as the Eigen::Ref types libpinocchio_default.so is instantiated for: calls
    // into the library instead of compiling the algorithms here)
    const ConstRef qp(d.qp), vp(d.vp), zero(d.zero);
    if (mid)
    {
      // tau = C v + g, M, d tau/dq, d tau/dv, joint Jacobians and placements in one pass
      data.M.setZero();
      pinocchio::computeRNEADerivatives(model, data, qp, vp, zero);
      data.M.triangularView<Eigen::StrictlyLower>() = data.M.transpose();
      d.f = -data.tau;
      d.lhs = data.M + wd * data.dtau_dv + wk * data.dtau_dq;
    }
    else
    {
      // M (full symmetric, as Python's crba) with the joint Jacobians and placements: the WORLD
      // convention of CRBA computes data.J and data.oMi as computeJointJacobians does
      data.M.setZero();
      pinocchio::crba(model, data, qp, pinocchio::Convention::WORLD);
      data.M.triangularView<Eigen::StrictlyLower>() = data.M.transpose();
      d.f = -pinocchio::rnea(model, data, qp, vp, zero);
      d.lhs = data.M;
    }
    d.Kfv.setZero(nv); // euler's right-hand side needs K v (the stiffness Jacobians times v)
    if (cw_frame >= 0)
    {
      d.J6.setZero();
      pinocchio::getFrameJacobian(
        model, data, static_cast<pinocchio::FrameIndex>(cw_frame), pinocchio::LOCAL_WORLD_ALIGNED,
        d.J6);
      d.f.noalias() += d.J6.topRows<3>().transpose() * cw_force;
    }
    // actuators work in the standard coordinates: their forces enter as S^-1 tau, S^-1 K S^-1
    lift(A_rows_, d.qe, d.q_std);
    lift(A_rows_, vi, d.v_std);
    const Mat * K = nullptr;
    const Mat * D = nullptr;
    Mat Kext, Dext;
    d.tau.setZero(nv);
    if (actuator_kind == ACT_IDEAL)
    {
      d.tau.noalias() = ideal_map * Eigen::Map<const Eigen::Matrix<double, 6, 1>>(command);
    }
    else if (actuator_kind == ACT_SEA)
    {
      // SeaActuators.forces (with _drive and _friction_torques)
      const SeaParams & p = sea;
      for (int k = 0; k < 6; ++k)
      {
        const double ratio = command[k] / p.torque_per_amp[k];
        const double lim = p.current_limit[k];
        d.i_cmd[k] = ratio < -lim ? -lim : (ratio > lim ? lim : ratio); // np.clip
        const double demand = p.current_mode ? d.i_cmd[k] : ratio;
        const double emf = p.emf_per_speed[k] * d.v_std[p.out_v[k]];
        const std::array<double, 4> r = drive_one(
          sea_state.current[k], demand, emf, dt, p.R[k], p.L[k], p.bandwidth, p.bus, lim,
          p.current_mode);
        d.i_end[k] = r[0];
        d.i_avg[k] = r[1];
        d.v_avg[k] = r[2];
        d.di[k] = r[3];
      }
      for (int k = 0; k < 4; ++k)
      {
        const double ts = p.k[k] * (d.q_std[p.rotor_q[k]] - d.q_std[p.segment_q[k]])
                          + p.b * (d.v_std[p.rotor_v[k]] - d.v_std[p.segment_v[k]]);
        d.tau[p.segment_v[k]] += ts;
        d.tau[p.rotor_v[k]] -= ts;
      }
      for (int k = 0; k < 6; ++k)
        d.tau[p.out_v[k]] += p.torque_per_amp[k] * d.i_avg[k];
      // lhs -= w_D S^-1 D S^-1 + w_K S^-1 K S^-1: the constant springs (K, D0, scaled once per
      // dt) and D's diagonal terms (friction, back-EMF under bus saturation)
      if (d.sea_dt != dt || d.sea_mid != mid)
      {
        d.sea_lhs = wd * unscale2.cwiseProduct(p.D0) + wk * unscale2.cwiseProduct(p.K);
        d.sea_Ks = unscale2.cwiseProduct(p.K);
        d.sea_dt = dt;
        d.sea_mid = mid;
      }
      d.lhs -= d.sea_lhs;
      for (int k = 0; k < 4; ++k)
      {
        const int j = p.rotor_v[k];
        const std::array<double, 2> tf = friction_one(d.v_std[j], p.brk, p.cou, p.visc, p.ws, p.wl);
        d.tau[j] += tf[0];
        d.lhs(j, j) -= wd * (unscale2(j, j) * tf[1]);
      }
      for (int k = 0; k < 6; ++k)
      {
        const int j = p.out_v[k];
        d.lhs(j, j) -= wd * (unscale2(j, j) * (p.torque_per_amp[k] * d.di[k] * p.emf_per_speed[k]));
      }
      if (euler)
        d.Kfv.noalias() += d.sea_Ks * d.vp; // euler's K v
    }
    else if (actuator_kind == ACT_EXTERNAL && external != nullptr)
    {
      d.tau = Eigen::Map<const Vec>(external->tau, nv);
      if (external->K != nullptr)
      {
        Kext = Eigen::Map<const RowMat>(external->K, nv, nv);
        K = &Kext;
      }
      if (external->D != nullptr)
      {
        Dext = Eigen::Map<const RowMat>(external->D, nv, nv);
        D = &Dext;
      }
    }
    d.f += unscale.cwiseProduct(d.tau);
    if (D != nullptr)
      d.lhs -= wd * unscale2.cwiseProduct(*D);
    if (K != nullptr)
    {
      d.Ks = unscale2.cwiseProduct(*K);
      d.lhs -= wk * d.Ks;
      if (euler)
        d.Kfv.noalias() += d.Ks * d.vp;
    }
    // the feet
    const double r = foot_radius;
    for (int s = 0; s < 2; ++s)
    {
      const auto fid = static_cast<pinocchio::FrameIndex>(foot_ids[s]);
      const Vec3 centre = pinocchio::updateFramePlacement(model, data, fid).translation();
      d.J6.setZero();
      pinocchio::getFrameJacobian(model, data, fid, pinocchio::LOCAL_WORLD_ALIGNED, d.J6);
      Mat3x & Jw = d.Jw[s];
      Mat3x & Jc = d.Jc[s];
      Jw = d.J6.bottomRows<3>();
      Jc = d.J6.topRows<3>(); // the contact point's material Jacobian: v_c = v_p + omega x (-r z)
      Jc.row(0) -= r * Jw.row(1);
      Jc.row(1) += r * Jw.row(0);
      const Vec3 point(centre[0], centre[1], centre[2] - r);
      d.vc[s].noalias() = Jc * d.vp;
      // the travel angle within half a turn of the boom's unwrapped yaw (model.travel_angle)
      const double x = qp[yaw_q] + std::remainder(std::atan2(point[0], -point[1]) - qp[yaw_q], 6.283185307179586);
      const double h = terrain.height(travel_radius * x);
      FootContact & contact = feet[s];
      if (contact.mode == STICK && share != 0.0)
      {
        const Vec3 w = Jw * d.vp; // Plant._rolling: r (w_y, -w_x), the anchor at q_m
        contact.anchor[0] += (share * dt) * (r * w[1]);
        contact.anchor[1] += (share * dt) * (r * -w[0]);
      }
      ContactForce & cf = d.cf[s];
      cf = evaluate_contact(ground, contact, point, d.vc[s], h);
      if (cf.penetration > 0)
      {
        // f += Jc^T F; lhs -= Jc^T (w_K dF/dp + w_D dF/dv) Jc, as three rank-one updates
        d.f.noalias() += Jc.transpose() * cf.force;
        const Mat3 W = wk * cf.dF_dp + wd * cf.dF_dv;
        d.G.noalias() = W * Jc;
        for (int i = 0; i < 3; ++i)
          d.lhs.noalias() -= Jc.row(i).transpose() * d.G.row(i);
        if (euler)
          d.Kfv.noalias() += Jc.transpose() * (cf.dF_dp * d.vc[s]);
      }
      last_feet[s].height = h;
      last_feet[s].point = point;
      last_feet[s].velocity = d.vc[s];
    }
    project(d.lhs, d.lhs_r); // Apt @ lhs @ Ap
    project(d.f, d.proj);
    d.rhs = dt * d.proj;
    if (euler)
    {
      project(d.Kfv, d.proj);
      d.rhs += (dt * dt) * d.proj;
    }
    // Plant._apply_stops at the evaluation point
    bool touched = false;
    Vec pen;
    {
      Vec & c = d.c;
      c.noalias() = stop_rows * d.qe;
      for (long j = 0; j < c.size(); ++j)
        if (c[j] < stop_lower[j] || c[j] > stop_upper[j])
          touched = true;
      if (touched)
      {
        Vec tau_s, kd, dd;
        stops(d.qe, vi, tau_s, kd, dd, pen);
        const Mat Ks = stop_rows.transpose() * kd.asDiagonal() * stop_rows;
        d.rhs.noalias() += dt * (stop_rows.transpose() * tau_s);
        if (euler)
          d.rhs.noalias() += (dt * dt) * (Ks * vi);
        d.lhs_r -= wk * Ks + wd * (stop_rows.transpose() * dd.asDiagonal() * stop_rows);
      }
    }
    d.lu.compute(d.lhs_r);
    d.dv = d.lu.solve(d.rhs);
    if (actuator_kind == ACT_SEA)
    {
      // SeaActuators.advance: commit the step's end current
      for (int k = 0; k < 6; ++k)
      {
        sea_state.current[k] = d.i_end[k];
        sea_state.voltage[k] = d.v_avg[k];
        sea_state.current_command[k] = d.i_cmd[k];
        sea_state.motor_torque[k] = sea.torque_per_amp[k] * d.i_avg[k];
      }
    }
    // the contact force the step applied (midpoint: the trapezoidal average; euler: its end)
    lift(Ap_rows_, d.dv, d.dvp);
    if (mid)
    {
      d.dq_share = (0.25 * dt) * d.dvp;
      d.dv_share = 0.5 * d.dvp;
    }
    else
    {
      d.dq_share = dt * (d.vp + d.dvp);
      d.dv_share = d.dvp;
    }
    vi += d.dv;
    qi = d.qe + ((mid ? 0.5 : 1.0) * dt) * vi;
    d.vp_new = d.vp + d.dvp;
    for (int s = 0; s < 2; ++s)
    {
      FootContact & contact = feet[s];
      if (contact.mode == STICK) // the anchor follows the rolling over the rest of the step
      {
        const Vec3 w = d.Jw[s] * d.vp_new;
        contact.anchor[0] += ((1.0 - share) * dt) * (r * w[1]);
        contact.anchor[1] += ((1.0 - share) * dt) * (r * -w[0]);
      }
      ContactForce & cf = d.cf[s];
      ContactForce & applied = last_feet[s].applied;
      applied = cf;
      if (cf.penetration > 0)
        applied.force = cf.force + cf.dF_dp * (d.Jc[s] * d.dq_share)
                        + cf.dF_dv * (d.Jc[s] * d.dv_share);
    }
    time += dt;
    last_stops_touched = touched;
    if (touched)
      last_stop_penetration = pen;
    StepResult res;
    if (!(qi.allFinite() && vi.allFinite()))
    {
      res.code = 1;
      return res;
    }
    if (touched && pen.size() > 0)
    {
      Eigen::Index k;
      const double worst = pen.maxCoeff(&k);
      if (worst > max_penetration)
      {
        res.code = 2;
        res.stop = static_cast<int>(k);
        res.value = worst;
      }
    }
    return res;
  }

} // namespace atrias_core
