// One plant step: a line-by-line port of atrias_pin.sim.plant.Plant.step (read that first: the
// comments here only point at the Python lines they mirror).
#include "plant_core.hpp"

#include <pinocchio/algorithm/crba.hpp>
#include <pinocchio/algorithm/frames.hpp>
#include <pinocchio/algorithm/rnea.hpp>
#include <pinocchio/multibody.hpp>

#include <utility>
#include <vector>

#include <cmath>

#include "py_numerics.hpp"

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
    Vec qe, qp, vp, v_pred, vp_f, zero, f, q_std, v_std, tau, rhs, dv, dvp, vp_new, dq_share, dv_share;
    Mat lhs, Ks, lhs_r, T;
    Vec c, proj, Kfv;
    Mat sea_lhs, sea_Ks; // the SEA's constant part of the step matrix, for sea_dt and sea_mid
    double sea_dt = -1.0;
    bool sea_mid = false;
    Mat6x J6;
    Mat3x Jw[2], Jc[2], Jr[2];
    Vec3 vc[2], point[2];
    double h[2] = {0.0, 0.0};
    // the contact solve (Plant._solve_contacts), per foot
    bool active[2] = {false, false};
    Vec3 p0[2], shift[2];
    double d_start[2] = {0.0, 0.0}, on[2] = {1.0, 1.0};
    ContactForce law[2], next[2];
    Vec3 predicted[2];
    bool excess[2] = {false, false};
    double v_prev[2][2] = {{0.0, 0.0}, {0.0, 0.0}};
    Vec dv_new, b, w13;
    Mat lhs_c;
    Mat3x G;
    // the step's linear solve x = lhs^-1 rhs: Gaussian elimination with partial (row) pivoting, as
    // numpy.linalg.solve (LAPACK's dgesv) does, written out for the step's small dense system (13
    // unknowns with SEAs): Eigen's PartialPivLU took ~1.5x the instructions at this size (12 k
    // against 8.2 k a solve, callgrind); a singular lhs gives non-finite x, which the step reports
    std::vector<double> lu_a;
    std::vector<int> lu_piv;
    void solve(const Mat & lhs, const Vec & rhs, Vec & x)
    {
      const int n = static_cast<int>(lhs.rows());
      lu_a.assign(lhs.data(), lhs.data() + static_cast<size_t>(n) * n); // column-major
      lu_piv.resize(static_cast<size_t>(n));
      double * A = lu_a.data();
      for (int k = 0; k < n; ++k)
      {
        int p = k;
        double best = std::fabs(A[k + k * n]);
        for (int i = k + 1; i < n; ++i)
        {
          const double m = std::fabs(A[i + k * n]);
          if (m > best)
          {
            best = m;
            p = i;
          }
        }
        lu_piv[static_cast<size_t>(k)] = p;
        if (p != k)
          for (int j = 0; j < n; ++j)
            std::swap(A[k + j * n], A[p + j * n]);
        double * __restrict ck = A + k * n; // column k (distinct from the columns j it updates)
        const double inv = 1.0 / ck[k];
        for (int i = k + 1; i < n; ++i)
          ck[i] *= inv;
        for (int j = k + 1; j < n; ++j)
        {
          double * __restrict cj = A + j * n;
          const double akj = cj[k];
          if (akj != 0.0)
            for (int i = k + 1; i < n; ++i)
              cj[i] -= ck[i] * akj;
        }
      }
      x = rhs;
      for (int k = 0; k < n; ++k)
        if (lu_piv[static_cast<size_t>(k)] != k)
          std::swap(x[k], x[lu_piv[static_cast<size_t>(k)]]);
      for (int j = 0; j < n; ++j) // L y = P b (unit diagonal)
      {
        const double xj = x[j];
        for (int i = j + 1; i < n; ++i)
          x[i] -= A[i + j * n] * xj;
      }
      for (int j = n - 1; j >= 0; --j) // U x = y
      {
        x[j] /= A[j + j * n];
        const double xj = x[j];
        for (int i = 0; i < j; ++i)
          x[i] -= A[i + j * n] * xj;
      }
    }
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

  // Plant._solve_contacts
  void PlantCore::solve_contacts(FootContact * feet, double dt, double share)
  {
    Dynamics & d = *dyn_;
    const long n = A.cols();
    const bool mid = midpoint;
    const double a_p = mid ? 0.25 * dt : dt;
    const double r = foot_radius;
    bool any = false;
    for (int s = 0; s < 2; ++s)
    {
      FootContact & contact = feet[s];
      const Vec3 & point = d.point[s];
      const Vec3 & vc = d.vc[s];
      const double h = d.h[s];
      d.active[s] = false;
      if (contact.mode == STICK && share != 0.0)
      {
        const Vec3 w = d.Jw[s] * d.vp; // Plant._rolling: r (w_y, -w_x), the anchor at q_m
        contact.anchor[0] += (share * dt) * (r * w[1]);
        contact.anchor[1] += (share * dt) * (r * -w[0]);
      }
      const double d_start = h - (point[2] - (mid ? (0.5 * dt) * vc[2] : 0.0));
      const double d_end = h - (point[2] + ((mid ? 0.5 : 1.0) * dt) * vc[2]);
      if (d_start <= 0.0 && d_end <= 0.0)
      {
        contact.mode = NONE;
        continue;
      }
      const Vec3 start = mid ? Vec3(point - (0.5 * dt) * vc) : point;
      const double theta = d_start >= 0.0 ? 0.0 : -d_start / (d_end - d_start);
      if (contact.mode == NONE)
      {
        contact.mode = STICK;
        const Vec3 at = start + (theta * dt) * vc;
        contact.anchor[0] = at[0];
        contact.anchor[1] = at[1];
        contact.reanchored = true;
      }
      d.shift[s].setZero();
      if (mid && theta > 0.0)
      {
        d.shift[s][0] = (0.5 * theta * dt) * vc[0];
        d.shift[s][1] = (0.5 * theta * dt) * vc[1];
      }
      d.p0[s] = mid ? point : Vec3(point + dt * vc);
      d.d_start[s] = d_start;
      d.on[s] = mid ? 1.0 - theta : 1.0;
      d.active[s] = true;
      any = true;
    }
    FootReport * rep = last_feet.data();
    if (!any)
    {
      d.solve(d.lhs_r, d.rhs, d.dv);
      for (int s = 0; s < 2; ++s)
      {
        rep[s].applied = ContactForce();
        rep[s].applied.penetration = d.h[s] - d.point[s][2];
      }
      return;
    }
    // law(side, dv, band)
    auto law = [&](int s, const Vec & dv, bool band, bool & excess) {
      const Vec3 w = d.Jr[s] * dv;
      const Vec3 p = d.p0[s] + a_p * w;
      const double h = d.h[s];
      std::array<double, 2> ds{h - p[2], 1.0};
      if (mid)
        ds = step_depth(d.d_start[s], h - p[2]);
      return contact_force(ground, feet[s].mode, feet[s].anchor, Vec3(p + d.shift[s]),
                           Vec3(d.vc[s] + w), h, band, &ds[0], ds[1], d.on[s], excess);
    };
    d.dv.setZero(n);
    bool unused = false;
    for (int s = 0; s < 2; ++s)
      if (d.active[s])
      {
        d.law[s] = law(s, d.dv, false, unused);
        d.v_prev[s][0] = d.vc[s][0];
        d.v_prev[s][1] = d.vc[s][1];
      }
    bool converged = false;
    for (int it = 0; it < newton_iterations; ++it)
    {
      d.lhs_c = d.lhs_r;
      d.b = d.rhs;
      for (int s = 0; s < 2; ++s)
        if (d.active[s])
        {
          const Mat3 W = a_p * d.law[s].dF_dp + d.law[s].dF_dv;
          d.G.noalias() = W * d.Jr[s];
          d.lhs_c.noalias() -= dt * d.Jr[s].transpose().lazyProduct(d.G); // 13x3 by 3x13: no GEMM
          const Vec3 res = d.law[s].force - d.G * d.dv;
          d.b.noalias() += dt * (d.Jr[s].transpose() * res);
        }
      d.solve(d.lhs_c, d.b, d.dv_new);
      bool done = true, any_excess = false;
      for (int s = 0; s < 2; ++s)
        if (d.active[s])
        {
          const Mat3 W = a_p * d.law[s].dF_dp + d.law[s].dF_dv;
          d.w13 = d.dv_new - d.dv;
          d.predicted[s] = d.law[s].force + W * (d.Jr[s] * d.w13);
          const Vec3 wn = d.Jr[s] * d.dv_new;
          const double vt0 = d.vc[s][0] + wn[0], vt1 = d.vc[s][1] + wn[1];
          const bool reversed = feet[s].mode == SLIP
                                && (vt0 * d.v_prev[s][0] + vt1 * d.v_prev[s][1]) < 0.0;
          d.next[s] = law(s, d.dv_new, reversed, d.excess[s]);
          const double big = d.next[s].force.cwiseAbs().maxCoeff();
          if ((d.next[s].force - d.predicted[s]).cwiseAbs().maxCoeff() > newton_tol * py_max(1.0, big))
            done = false;
          any_excess = any_excess || d.excess[s];
          d.v_prev[s][0] = vt0;
          d.v_prev[s][1] = vt1;
        }
      if (done && !any_excess)
      {
        d.dv = d.dv_new;
        converged = true;
        break;
      }
      for (int s = 0; s < 2; ++s)
        if (d.active[s])
        {
          if (done && d.excess[s]) // converged sticking beyond mu_stick F_n: the foot slides
          {
            feet[s].mode = SLIP;
            d.next[s] = law(s, d.dv_new, false, unused);
          }
          d.law[s] = d.next[s];
        }
      d.dv = d.dv_new;
    }
    (void)converged;
    // the applied forces: the law linearised at the last iterate
    for (int s = 0; s < 2; ++s)
      if (d.active[s])
      {
        rep[s].applied = d.next[s];
        rep[s].applied.force = d.predicted[s];
      }
    // slip -> stick: a foot ending the step slower than v_limit sticks at its end point
    const double end = mid ? 0.5 * dt : dt;
    for (int s = 0; s < 2; ++s)
    {
      if (!d.active[s])
      {
        rep[s].applied = ContactForce();
        rep[s].applied.penetration = d.h[s] - d.point[s][2];
        continue;
      }
      FootContact & c = feet[s];
      const Vec3 vend = d.vc[s] + d.Jr[s] * d.dv;
      if (c.mode == SLIP && std::hypot(vend[0], vend[1]) < ground.v_limit)
      {
        const Vec3 p_end = d.point[s] + end * vend;
        c.mode = STICK;
        c.anchor[0] = p_end[0];
        c.anchor[1] = p_end[1];
        c.reanchored = true;
      }
    }
  }

  StepResult PlantCore::step_n(
    double * q, double * v, double * a_prev, double & time, FootContact * feet,
    SeaState sea_state, const double * command, int n, double dt,
    const ExternalForces * external)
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
      res = step_once(q, v, a_prev, time, feet, sea_state, command, dt, external, refine);
      res.steps = s + 1;
      if (res.code != 0)
        return res;
    }
    return res;
  }

  StepResult PlantCore::step_once(
    double * q, double * v, double * a_prev, double & time, FootContact * feet,
    SeaState sea_state, const double * command, double dt, const ExternalForces * external,
    bool refine_now)
  {
    Dynamics & d = *dyn_;
    const pinocchio::Model & model = d.model;
    pinocchio::Data & data = d.data;
    const int nv = model.nv;
    const long n = A.cols();
    Eigen::Map<Vec> qi(q, n), vi(v, n), ai(a_prev, n);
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
    // the multibody forces -(C v + g) by RNEA and M by CRBA, at the evaluation point, without
    // their Jacobians: midpoint evaluates the Coriolis forces at the predicted mid-step velocity
    // v + dt/2 a_prev, euler at v
    if (mid)
    {
      d.v_pred = vi + (0.5 * dt) * ai;
      lift(Ap_rows_, d.v_pred, d.vp_f);
    }
    // (the arguments as the Eigen::Ref types libpinocchio_default.so is instantiated for: calls
    // into the library instead of compiling the algorithms here)
    const ConstRef qp(d.qp), vp_f(mid ? d.vp_f : d.vp), zero(d.zero);
    // M (full symmetric, as Python's crba) with the joint Jacobians and placements: the WORLD
    // convention of CRBA computes data.J and data.oMi as computeJointJacobians does
    data.M.setZero();
    pinocchio::crba(model, data, qp, pinocchio::Convention::WORLD);
    data.M.triangularView<Eigen::StrictlyLower>() = data.M.transpose();
    // the feet: the contact point, its material Jacobian (reduced: Jr = Jc Ap), the terrain, from
    // CRBA's placements and joint Jacobians; a contact transient (m_sub > 1) re-runs the step as
    // substeps before anything else of this one is computed
    const double r = foot_radius;
    int m_sub = 1;
    double worst = 0.0;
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
      Mat3x & Jr = d.Jr[s];
      Jr.setZero(3, n);
      for (long j = 0; j < n; ++j)
        for (const auto & [a, w] : ap_cols_[static_cast<size_t>(j)])
          Jr.col(j) += w * Jc.col(a);
      d.point[s] = Vec3(centre[0], centre[1], centre[2] - r);
      d.vc[s].noalias() = Jc * d.vp;
      // the travel angle within half a turn of the boom's unwrapped yaw (model.travel_angle)
      const Vec3 & point = d.point[s];
      const double x = qp[yaw_q] + std::remainder(std::atan2(point[0], -point[1]) - qp[yaw_q], 6.283185307179586);
      d.h[s] = terrain.height(travel_radius * x);
      // contact_substeps
      const double back = mid ? 0.5 * dt : 0.0;
      const Vec3 & vc = d.vc[s];
      if (d.h[s] - (point[2] - back * vc[2]) > 0.0 || d.h[s] - (point[2] + (dt - back) * vc[2]) > 0.0)
        worst = py_max(worst, std::sqrt(vc.dot(vc)));
    }
    if (refine_now)
    {
      const double c = std::ceil(dt * worst / refine_length);
      m_sub = static_cast<int>(py_min(static_cast<double>(refine_max), py_max(1.0, c)));
    }
    if (m_sub > 1)
    {
      StepResult res;
      if (actuator_kind == ACT_EXTERNAL)
      {
        res.code = 4;
        res.value = m_sub;
        return res;
      }
      for (int k = 0; k < m_sub; ++k)
      {
        res = step_once(q, v, a_prev, time, feet, sea_state, command, dt / m_sub, external, false);
        if (res.code != 0)
          return res;
      }
      return res;
    }
    d.f = -pinocchio::rnea(model, data, qp, vp_f, zero);
    d.lhs = data.M;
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
    solve_contacts(feet, dt, share);
    lift(Ap_rows_, d.dv, d.dvp);
    vi += d.dv;
    ai = d.dv / dt; // the next step's predictor (midpoint)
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
      last_feet[s].height = d.h[s];
      last_feet[s].point = d.point[s];
      last_feet[s].velocity = d.vc[s];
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
