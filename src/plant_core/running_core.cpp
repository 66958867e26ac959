// The running controller's whole tick (see running_core.hpp): every expression in the order of the
// Python reference, atrias_pin/control/running.py and the blocks it calls.
#include "running_core.hpp"
#include "py_numerics.hpp"

#include <Eigen/Dense>

#include <cmath>
#include <limits>
#include <stdexcept>

namespace atrias_core
{
  namespace
  {
    constexpr double NaN = std::numeric_limits<double>::quiet_NaN();
    constexpr double PI = 3.141592653589793;
    constexpr double TAU = 6.283185307179586;
    inline double clamp(double x, double lo, double hi) { return py_min(py_max(x, lo), hi); }
    // numpy.polynomial.polynomial.polyval for a float (policies._horner), coefficients lowest first
    inline double horner(const std::vector<double> & c, double x)
    {
      const size_t n = c.size();
      double c0 = c[n - 1] + x * 0;
      for (size_t i = 2; i <= n; ++i)
        c0 = c[n - i] + c0 * x;
      return c0;
    }
  } // namespace

  void CubicPlan::make(double t0, double T, const double * p0, const double * v0, const double * pe,
                       const double * ve)
  {
    if (!(T > 0 && std::isfinite(T)))
      throw std::invalid_argument("CubicPlan: the duration must be finite and > 0 s");
    valid = true;
    start = t0;
    duration = T;
    const double T2 = std::pow(T, 2.0), T3 = std::pow(T, 3.0);
    for (int k = 0; k < 2; ++k)
    {
      d[k] = p0[k];
      c[k] = v0[k];
      b[k] = (3.0 * (pe[k] - p0[k]) - (2.0 * v0[k] + ve[k]) * T) / T2;
      a[k] = (2.0 * (p0[k] - pe[k]) + (v0[k] + ve[k]) * T) / T3;
      p1[k] = pe[k];
      v1[k] = ve[k];
    }
  }

  void CubicPlan::eval(double time, double * p, double * v, double * acc) const
  {
    double t = time - start;
    if (t >= duration)
    {
      for (int k = 0; k < 2; ++k)
      {
        p[k] = p1[k];
        v[k] = v1[k];
        acc[k] = 0.0;
      }
      return;
    }
    t = py_max(t, 0.0);
    for (int k = 0; k < 2; ++k)
    {
      p[k] = ((a[k] * t + b[k]) * t + c[k]) * t + d[k];
      v[k] = (3.0 * a[k] * t + 2.0 * b[k]) * t + c[k];
      acc[k] = 6.0 * a[k] * t + 2.0 * b[k];
    }
  }

  RunningControllerCore::RunningControllerCore(const RunningConfig & config, StateEstimatorCore & estimator,
                                               StanceCore & left, StanceCore & right, SeaLoopCore & sea,
                                               SwingPDCore & swing)
  : c_(config)
  , est_core_(estimator)
  , stance_{&left, &right}
  , sea_(sea)
  , swing_(swing)
  {
    if (c_.policy_p.empty() || c_.policy_dp.empty() || c_.policy_ddp.empty())
      throw std::invalid_argument("RunningControllerCore: the policy's coefficients are empty");
    nq_ = estimator.nq();
    b_ = N_ENC + 2 * nq_;
    est_.assign(estimator.out_size(), 0.0);
    terms_.assign(STANCE_OUT, 0.0);
    if (left.nv() != nq_ || right.nv() != nq_)
      throw std::invalid_argument("RunningControllerCore: the stance kernels' nv is not the estimator's nq");
  }

  void RunningControllerCore::finish_estimate()
  {
    est_core_.finish(est_.data());
  }

  // ------------------------------------------------------------------------------ contact (Fig. 8)
  void RunningControllerCore::contact_update(ContactMachine & m, double t, double fy, double L, double Ld)
  {
    const bool has_prev = m.has_prev;
    const double prev = m.prev;
    m.has_prev = true;
    m.prev = Ld;
    m.event = -1;
    int nw = -1, kind = -1;
    switch (m.phase)
    {
    case 0:
      if (fy > c_.f_touchdown && L < c_.max_leg_length)
        nw = 1;
      break;
    case 1:
      if (fy > c_.f_loaded)
        nw = 2;
      else if (fy < c_.f_touchdown)
      {
        nw = 0;
        kind = 6;
      }
      break;
    case 2:
      if (has_prev && prev < 0.0 && 0.0 <= Ld)
        nw = 3;
      break;
    case 3:
      if (L > c_.max_leg_length)
        nw = 5;
      else if (fy < c_.f_loaded)
        nw = 4;
      break;
    case 4:
      if (L > c_.max_leg_length || fy < c_.f_touchdown)
        nw = 5;
      else if (fy > c_.f_loaded && Ld < 0.0)
        nw = 2;
      break;
    case 5:
      if (t - m.entered >= c_.escape_time - 1e-12)
        nw = 0;
      break;
    }
    if (nw >= 0)
    {
      m.phase = nw;
      m.entered = t;
      m.event = kind >= 0 ? kind : nw;
      if (nw == 1)
        m.last_touchdown = t;
      else if (nw == 5)
        m.last_takeoff = t;
    }
  }

  double RunningControllerCore::filter_step(double x)
  {
    return c_.primary_filter.step(x, fx1_, fx2_, fy1_, fy2_);
  }

  // ------------------------------------------------------------------------------ policy, stages
  double RunningControllerCore::policy(double t) const
  {
    return t < c_.switch_time ? horner(c_.policy_p, t) : c_.final_angle;
  }

  double RunningControllerCore::policy_rate(double t) const
  {
    return t < c_.switch_time ? horner(c_.policy_dp, t) : 0.0;
  }

  double RunningControllerCore::policy_acceleration(double t) const
  {
    return t < c_.switch_time ? horner(c_.policy_ddp, t) : 0.0;
  }

  void RunningControllerCore::set_policy(const std::vector<double> & p, const std::vector<double> & dp,
                                         const std::vector<double> & ddp, double switch_time, double final_angle)
  {
    if (p.empty() || dp.empty() || ddp.empty())
      throw std::invalid_argument("RunningControllerCore: the policy's coefficients are empty");
    c_.policy_p = p;
    c_.policy_dp = dp;
    c_.policy_ddp = ddp;
    c_.switch_time = switch_time;
    c_.final_angle = final_angle;
  }

  void RunningControllerCore::alpha(double t_policy, double * a3)
  {
    if (stage_ != 3)
    {
      const double v = scal()[E_COM_VELOCITY_AVERAGE];
      const double x_foot = v * last_stance_duration_ / 2.0
                            + c_.placement_gain * (v - desired_speed(time_));
      a3[0] = std::acos(clamp(x_foot / c_.rest_length, -0.9, 0.9));
      a3[1] = a3[2] = 0.0;
      return;
    }
    const double t = py_max(t_policy, 0.0);
    a3[0] = policy(t);
    a3[1] = policy_rate(t);
    a3[2] = policy_acceleration(t);
  }

  double RunningControllerCore::desired_speed(double t) const
  {
    if (stage_ == 1 || !c_.mode_run)
      return c_.hop_desired_speed;
    return py_min(c_.running_speed, c_.acceleration * py_max(t - accelerate_from_, 0.0));
  }

  double RunningControllerCore::stage_energy(double t) const
  {
    if (stage_ == 3 || c_.start_energy_system)
      return c_.target_energy;
    const double v = desired_speed(t);
    const double share = c_.running_speed > 0 ? v / c_.running_speed : 1.0;
    const double y = c_.hop_apex_height + share * (c_.running_apex_height - c_.hop_apex_height);
    return c_.mass * (c_.gravity * y + 0.5 * v * v);
  }

  void RunningControllerCore::advance_stage(double t, double speed)
  {
    if (stage_ == 1 && c_.mode_run && t - start_time_ >= c_.hop_time)
    {
      stage_ = 2;
      accelerate_from_ = t;
    }
    else if (stage_ == 2)
    {
      const double mean = 0.5 * (speed + last_takeoff_speed_);
      const bool at_speed = desired_speed(t) >= c_.running_speed
                            && std::abs(mean - c_.running_speed) <= c_.speed_tolerance;
      strides_at_speed_ = at_speed ? strides_at_speed_ + 1 : 0;
      if (strides_at_speed_ >= c_.switch_strides)
        stage_ = 3;
    }
    last_takeoff_speed_ = speed;
  }

  void RunningControllerCore::integrate_energy_offset()
  {
    const double free = 1.0 - static_cast<double>(stiffness_saturated_)
                                / static_cast<double>(stance_ticks_ > 1 ? stance_ticks_ : 1);
    energy_offset_ = py_min(py_max(energy_offset_ + c_.integral_gain * free * (target_energy_ - energy_),
                               -c_.integral_limit),
                          c_.integral_limit);
  }

  // ------------------------------------------------------------------------------ swing targets
  void RunningControllerCore::leg_rates(int side, const double * a3, double * L3, double * phi3)
  {
    // swing.alpha_leg_rates (closed form) at the leg's COM offset and lever
    const double * lg = leg(side);
    const double lever = c_.boom_compensation ? lg[L_LEVER] : 1.0;
    const double ox = lg[L_COM_OFFSET], oy = lg[L_COM_OFFSET + 1];
    const double pitch = scal()[E_PITCH];
    const double l0 = c_.rest_length, a = a3[0];
    const double sa = std::sin(a), ca = std::cos(a);
    const double fx = lever * (ox + l0 * ca), fy = oy - l0 * sa + c_.foot_radius;
    const double dfx = -lever * l0 * sa, dfy = -l0 * ca;
    const double ddfx = -lever * l0 * ca, ddfy = l0 * sa;
    const double L = std::hypot(fx, fy);
    const double dL = (fx * dfx + fy * dfy) / L;
    const double ddL = (dfx * dfx + dfy * dfy + fx * ddfx + fy * ddfy - dL * dL) / L;
    const double L2 = L * L;
    const double dg = (fy * dfx - fx * dfy) / L2;
    const double ddg = (fy * ddfx - fx * ddfy) / L2 - 2.0 * dg * dL / L;
    const double ad = a3[1], add = a3[2];
    L3[0] = L;
    L3[1] = dL * ad;
    L3[2] = ddL * ad * ad + dL * add;
    phi3[0] = np_mod(std::atan2(fx, fy) - pitch, 2.0 * PI);
    phi3[1] = dg * ad;
    phi3[2] = ddg * ad * ad + dg * add;
  }

  void RunningControllerCore::apex_target(int side, double * out5)
  {
    double a3[3], L3[3], p3[3];
    alpha(0.0, a3);
    leg_rates(side, a3, L3, p3);
    out5[0] = a3[0];
    out5[1] = L3[0];
    out5[2] = L3[1];
    out5[3] = p3[0];
    out5[4] = p3[1];
  }

  void RunningControllerCore::plan_to_apex(int side, double t)
  {
    const double * lg = leg(side);
    double ap[5];
    apex_target(side, ap);
    double ta = std::isfinite(apex_time_) ? apex_time_ - t : 0.2;
    ta = py_max(ta, c_.min_time_to_apex);
    const double p0[2] = {lg[L_LENGTH], lg[L_ANGLE]}, v0[2] = {lg[L_LENGTH_RATE], lg[L_ANGLE_RATE]}, pe[2] = {ap[1], ap[3]}, ve[2] = {ap[2], ap[4]};
    plans_[side].make(t, ta, p0, v0, pe, ve);
  }

  double RunningControllerCore::prepare_length() const
  {
    return stage_ == 3 ? c_.prepare_length : py_min(c_.prepare_length, c_.retracted_length);
  }

  void RunningControllerCore::plan_prepare(int side, double t, CubicPlan & plan)
  {
    const double * lg = leg(side);
    double ap[5];
    apex_target(side, ap);
    const double p0[2] = {lg[L_LENGTH], lg[L_ANGLE]}, v0[2] = {lg[L_LENGTH_RATE], lg[L_ANGLE_RATE]}, pe[2] = {prepare_length(), ap[3]},
                 ve[2] = {0.0, 0.0};
    plan.make(t, c_.prepare_time, p0, v0, pe, ve);
  }

  double RunningControllerCore::primary_swing_targets(int side, double t, double * L3, double * phi3)
  {
    const CubicPlan & plan = plans_[side];
    const bool before_apex = !std::isfinite(apex_time_) || t < apex_time_;
    if (before_apex && plan.valid && t < plan.start + plan.duration)
    {
      double p[2], v[2], a[2];
      plan.eval(t, p, v, a);
      L3[0] = p[0];
      L3[1] = v[0];
      L3[2] = a[0];
      phi3[0] = p[1];
      phi3[1] = v[1];
      phi3[2] = a[1];
      double a3[3];
      alpha(0.0, a3);
      return a3[0];
    }
    const double tp = std::isfinite(apex_time_) ? t - apex_time_ : 0.0;
    double a3[3];
    alpha(tp, a3);
    leg_rates(side, a3, L3, phi3);
    return a3[0];
  }

  void RunningControllerCore::leg_limits(double Lv, double pv, double * Lc, double * pc) const
  {
    // swing.apply_leg_limits
    double L = clamp(Lv, c_.L_lo, c_.L_hi);
    double phi = clamp(pv, c_.phi_lo, c_.phi_hi);
    const double ls = c_.ls;
    const double half = std::acos(L / (2.0 * ls));
    const double tf = phi - half, tb = phi + half;
    const double tf2 = clamp(tf, c_.f_lo, c_.f_hi), tb2 = clamp(tb, c_.b_lo, c_.b_hi);
    if (tf2 != tf || tb2 != tb)
    {
      const double rho = tb2 - tf2;
      L = 2.0 * ls * std::cos(0.5 * rho);
      phi = 0.5 * (tf2 + tb2);
    }
    *Lc = L;
    *pc = phi;
  }

  void RunningControllerCore::set_targets(double targets[3][N_SEA], bool * mask, int side, const double * L3,
                                          const double * phi3)
  {
    double Lv = L3[0], Ld = L3[1], Ldd = L3[2], pv = phi3[0], pd = phi3[1], pdd = phi3[2];
    double Lc, pc;
    leg_limits(Lv, pv, &Lc, &pc);
    if (Lc != Lv)
      Ld = Ldd = 0.0;
    if (pc != pv)
      pd = pdd = 0.0;
    // swing.segment_trajectory
    const double ls = c_.ls;
    const double c = Lc / (2.0 * ls);
    const double cd = Ld / (2.0 * ls), cdd = Ldd / (2.0 * ls);
    const double s = std::sqrt(py_max(1.0 - c * c, 1e-12));
    const double h = std::acos(c);
    const double hd = -cd / s;
    const double hdd = -(cdd + c * cd * cd / (s * s)) / s;
    const int i = 2 * side, j = 2 * side + 1;
    targets[0][i] = pc - h;
    targets[1][i] = pd - hd;
    targets[2][i] = pdd - hdd;
    targets[0][j] = pc + h;
    targets[1][j] = pd + hd;
    targets[2][j] = pdd + hdd;
    mask[i] = mask[j] = true;
  }

  // ------------------------------------------------------------------------------ stance (eqs. 1-4)
  void RunningControllerCore::stance_step(int side, double dE, double * tau2, double * seg_acc2)
  {
    const double * sc = scal();
    const double * lg = leg(side);
    // StanceController.target_grf (eqs. 1-3, the friction cone)
    const double cx = sc[E_COM], cy = sc[E_COM + 1], fx = lg[L_FOOT_CONTACT], fy = lg[L_FOOT_CONTACT + 1];
    const double rx = cx - fx, ry = cy - fy;
    const double lv = std::hypot(rx, ry);
    const double vx = sc[E_COM_VELOCITY] - lg[L_FOOT_VELOCITY], vy = sc[E_COM_VELOCITY + 1] - lg[L_FOOT_VELOCITY + 1];
    const double lv_rate = (rx * vx + ry * vy) / lv;
    const double k0 = c_.k0;
    const double de = std::isfinite(dE) ? dE : 0.0;
    double k = k0 + c_.energy_sign * c_.energy_gain * de * lv_rate;
    k = py_min(py_max(k, c_.k_lo * k0), c_.k_hi * k0);
    const double magnitude = py_max(k * (rest_length_ - lv), 0.0);
    const double gsx = magnitude * rx / lv, gsy = magnitude * ry / lv;
    const double thdd = c_.trunk_kp * (c_.trunk_target - sc[E_PITCH]) - c_.trunk_kd * sc[E_PITCH_RATE];
    double sine = c_.trunk_inertia * thdd / (lv * (std::hypot(gsx, gsy) + 1.0));
    const double lim = c_.rotation_limit;
    sine = py_min(py_max(sine, -lim), lim);
    const double cr = std::sqrt(py_max(0.0, 1.0 - sine * sine));
    double x = cr * gsx - sine * gsy, y = sine * gsx + cr * gsy;
    const double norm = std::hypot(x, y);
    if (norm == 0.0)
      x = y = 0.0;
    else
    {
      double ang = std::atan2(y, x);
      if (ang < -0.5 * PI)
        ang += 2.0 * PI;
      const double beta = c_.friction_angle;
      const double clipped = py_min(py_max(ang, beta), PI - beta);
      if (clipped != ang)
      {
        x = norm * std::cos(clipped);
        y = norm * std::sin(clipped);
      }
    }
    double gx = x, gy = y;
    if (c_.boom_compensation)
    {
      const double lever = lg[L_LEVER];
      gx = gx / lever;
      gy = gy / lever;
    }
    // eq. (4): the stance terms, K z = [h + J^T F; -Jdot v]
    const double * q = est_.data() + N_ENC;
    const double * v = q + nq_;
    stance_[side]->compute(q, v, terms_.data());
    using M7 = Eigen::Matrix<double, 7, 7, Eigen::RowMajor>;
    using V7 = Eigen::Matrix<double, 7, 1>;
    const double * M = terms_.data() + ST_M;
    const double * h = terms_.data() + ST_H;
    const double * J = terms_.data() + ST_J;
    const double * Jdv = terms_.data() + ST_JDOT_V;
    const double * S = terms_.data() + ST_S;
    const double * T = terms_.data() + ST_T;
    const double * Tdv = terms_.data() + ST_TDOT_V;
    M7 K = M7::Zero();
    for (int r = 0; r < 5; ++r)
    {
      for (int cc = 0; cc < 5; ++cc)
        K(r, cc) = M[5 * r + cc];
      K(r, 5) = -S[2 * r];
      K(r, 6) = -S[2 * r + 1];
    }
    for (int r = 0; r < 2; ++r)
      for (int cc = 0; cc < 5; ++cc)
        K(5 + r, cc) = J[5 * r + cc];
    V7 rhs;
    for (int r = 0; r < 5; ++r)
      rhs(r) = h[r] + (J[r] * gx + J[5 + r] * gy);
    rhs(5) = -Jdv[0];
    rhs(6) = -Jdv[1];
    V7 z = K.partialPivLu().solve(rhs);
    const double tf = z(5), tb = z(6);
    // distribution._distribute
    const double a = 0.5 * (tf + tb), bb = 0.5 * (tf - tb), s = c_.torque_limit;
    const double l1 = c_.hip_weight, l2 = c_.leg_force_weight;
    if (!std::isfinite(a) || !std::isfinite(bb))
      throw std::domain_error("RunningControllerCore: the stance torques are not finite");
    double x1 = a, x2 = bb;
    int best = 0; // 0 interior, 1-4 edges f+ f- b+ b-, 5-8 vertices
    if (!std::isinf(s))
    {
      const double tol = 1e-12 * s, st = s + tol;
      if (!(std::abs(a + bb) <= st && std::abs(a - bb) <= st))
      {
        bool found = false;
        double cost_best = 0.0;
        const double inv = 1.0 / l1 + 1.0 / l2;
        const double edges[4][2] = {{1.0, 1.0}, {1.0, -1.0}, {-1.0, 1.0}, {-1.0, -1.0}};
        for (int e = 0; e < 4; ++e)
        {
          const double sigma = edges[e][0], c = edges[e][1] * s;
          const double mu = (c - a - sigma * bb) / inv;
          const double y1 = a + mu / l1, y2 = bb + sigma * mu / l2;
          if (std::abs(y1 + y2) <= st && std::abs(y1 - y2) <= st)
          {
            const double cost = l1 * std::pow(y1 - a, 2.0) + l2 * std::pow(y2 - bb, 2.0);
            if (!found || cost < cost_best)
            {
              found = true;
              cost_best = cost;
              best = 1 + e;
              x1 = y1;
              x2 = y2;
            }
          }
        }
        const double verts[4][2] = {{s, 0.0}, {-s, 0.0}, {0.0, s}, {0.0, -s}};
        for (int e = 0; e < 4; ++e)
        {
          const double y1 = verts[e][0], y2 = verts[e][1];
          const double cost = l1 * std::pow(y1 - a, 2.0) + l2 * std::pow(y2 - bb, 2.0);
          if (!found || cost < cost_best)
          {
            found = true;
            cost_best = cost;
            best = 5 + e;
            x1 = y1;
            x2 = y2;
          }
        }
        if (best == 1 || best == 2)
          x2 = std::copysign(s, x1 + x2) - x1;
        else if (best == 3 || best == 4)
          x2 = x1 - std::copysign(s, x1 - x2);
      }
    }
    const double tau_f = x1 + x2, tau_b = x1 - x2;
    double ach[2] = {gx, gy};
    V7 ydd = z;
    const bool saturated = best != 0;
    if (saturated)
    {
      M7 A = M7::Zero();
      A.leftCols<5>() = K.leftCols<5>();
      for (int r = 0; r < 5; ++r)
      {
        A(r, 5) = -J[r];
        A(r, 6) = -J[5 + r];
      }
      V7 r0;
      for (int r = 0; r < 5; ++r)
        r0(r) = h[r];
      r0(5) = -Jdv[0];
      r0(6) = -Jdv[1];
      V7 rr = r0 - (K.col(5) * tau_f + K.col(6) * tau_b);
      V7 sol = A.partialPivLu().solve(rr);
      ach[0] = sol(5);
      ach[1] = sol(6);
      ydd = sol;
    }
    // segment accelerations (full model): pdd = T^-1 (ydd - Tdot v)
    using M5 = Eigen::Matrix<double, 5, 5, Eigen::RowMajor>;
    Eigen::Map<const M5> Tm(T);
    Eigen::Matrix<double, 5, 1> rhs5;
    for (int r = 0; r < 5; ++r)
      rhs5(r) = ydd(r) - Tdv[r];
    Eigen::Matrix<double, 5, 1> pdd = M5(Tm).partialPivLu().solve(rhs5);
    tau2[0] = tau_f;
    tau2[1] = tau_b;
    seg_acc2[0] = pdd(3);
    seg_acc2[1] = pdd(4);
    double * o = stance_out_;
    o[SO_GRF_SPRING] = gsx;
    o[SO_GRF_SPRING + 1] = gsy;
    o[SO_STIFFNESS] = k;
    o[SO_GRF_TARGET] = gx;
    o[SO_GRF_TARGET + 1] = gy;
    o[SO_PITCH_ACC] = thdd;
    o[SO_ROTATION] = std::asin(sine);
    o[SO_LV] = lv;
    o[SO_LV_RATE] = lv_rate;
    o[SO_TAU_UNC] = tf;
    o[SO_TAU_UNC + 1] = tb;
    o[SO_TAU] = tau_f;
    o[SO_TAU + 1] = tau_b;
    o[SO_GRF_ACHIEVED] = ach[0];
    o[SO_GRF_ACHIEVED + 1] = ach[1];
    o[SO_SATURATED] = saturated ? 1.0 : 0.0;
    o[SO_SEG_ACC] = pdd(3);
    o[SO_SEG_ACC + 1] = pdd(4);
    has_stance_ = true;
  }

  // ------------------------------------------------------------------------------ reset, step
  void RunningControllerCore::reset(double t, const double * pos)
  {
    double vel[N_ENC] = {};
    if (c_.start_running)
      vel[c_.boom_yaw_ch] = c_.running_velocity_boom;
    est_core_.reset(pos, vel, nullptr, est_.data());
    finish_estimate();
    for (int k = 0; k < N_ENC; ++k)
      pos_[k] = pos[k];
    time_ = t;
    primary_ = c_.first_primary;
    for (int s = 0; s < 2; ++s)
    {
      const double fy = leg(s)[L_GRF_FILTERED + 1];
      ContactMachine & m = contacts_[s];
      m.phase = fy > c_.f_loaded ? 2 : (fy > c_.f_touchdown ? 1 : 0);
      m.entered = t;
      m.has_prev = false;
      m.event = -1;
      m.last_touchdown = m.last_takeoff = NaN;
    }
    energy_ = takeoff_time_ = energy_apex_ = takeoff_vx_ = takeoff_vy_ = takeoff_height_ = NaN;
    stage_ = c_.mode_run ? (c_.start_running ? 3 : 1) : 1;
    start_time_ = t;
    accelerate_from_ = NaN;
    strides_at_speed_ = 0;
    last_takeoff_speed_ = 0.0;
    target_energy_ = c_.mode_run ? stage_energy(t) : c_.hop_energy;
    apex_time_ = NaN;
    energy_offset_ = 0.0;
    stance_ticks_ = stiffness_saturated_ = 0;
    rebounds_ = 0;
    rest_length_ = c_.rest_length;
    last_stance_duration_ = 0.2;
    plans_[0].valid = plans_[1].valid = prepare_.valid = false;
    filter_reset(leg(primary_)[L_ANGLE]);
    sea_.reset(spring(), spring());
    swing_.reset();
    has_signals_ = false;
    started_ = true;
    if (c_.start_running)
    {
      // energy.sample(t, com velocity x, 0, com y)
      const double * sc = scal();
      const double vx = sc[E_COM_VELOCITY], vy = 0.0, y = sc[E_COM + 1];
      energy_ = c_.mass * (0.5 * (vx * vx + vy * vy) + c_.gravity * y);
      takeoff_time_ = t;
      takeoff_vx_ = vx;
      takeoff_vy_ = vy;
      takeoff_height_ = y;
      energy_apex_ = t + py_max(vy, 0.0) / c_.gravity;
      apex_time_ = t;
      return;
    }
    for (int s = 0; s < 2; ++s)
      if (!contacts_[s].in_stance())
        plan_to_apex(s, t);
  }

  void RunningControllerCore::step(double t, const double * pos, double * out)
  {
    if (!started_)
      throw std::logic_error("RunningControllerCore: step before reset");
    est_core_.update(pos, nullptr, est_.data());
    finish_estimate();
    for (int k = 0; k < N_ENC; ++k)
      pos_[k] = pos[k];
    time_ = t;
    for (int s = 0; s < 2; ++s)
    {
      const double * lg = leg(s);
      contact_update(contacts_[s], t, lg[L_GRF_FILTERED + 1], lg[L_LENGTH], lg[L_LENGTH_RATE]);
    }
    int prim = primary_, sec = 1 - primary_;
    const int ev = contacts_[prim].event;
    if (ev == 1)
    {
      touchdown_time_ = t;
      has_touchdown_ = true;
      stance_ticks_ = stiffness_saturated_ = 0;
      rebounds_ = 0;
      rest_length_ = c_.rest_length;
    }
    if (ev == 3)
    {
      rebounds_ += 1;
      if (rebounds_ > 1 && std::isfinite(energy_))
        integrate_energy_offset();
    }
    const bool too_short = ev == 5 && t - (has_touchdown_ ? touchdown_time_ : -1e9) < c_.min_stance_time;
    if (ev == 5 && !too_short)
    {
      const double * sc = scal();
      const double vx = sc[E_COM_VELOCITY_AVERAGE], vy = sc[E_COM_VELOCITY_AVERAGE + 1];
      const double ground = c_.height_takeoff_foot ? leg(prim)[L_FOOT_CONTACT + 1] : 0.0;
      const double y = sc[E_COM + 1] - ground;
      energy_ = c_.mass * (0.5 * (vx * vx + vy * vy) + c_.gravity * y);
      takeoff_time_ = t;
      takeoff_vx_ = vx;
      takeoff_vy_ = vy;
      takeoff_height_ = y;
      energy_apex_ = t + py_max(vy, 0.0) / c_.gravity;
      integrate_energy_offset();
      apex_time_ = energy_apex_;
      if (has_touchdown_)
        last_stance_duration_ = py_max(t - touchdown_time_, 0.05);
      advance_stage(t, vx);
      primary_ = prim = sec;
      sec = 1 - prim;
      plan_to_apex(prim, t);
      filter_reset(leg(prim)[L_ANGLE]);
    }
    if (!contacts_[prim].in_stance() && contacts_[sec].in_stance() && contacts_[sec].phase != 1)
    {
      primary_ = prim = sec;
      sec = 1 - prim;
    }
    if (c_.mode_run && stage_ != 3)
      target_energy_ = stage_energy(t);
    const double * sc = scal();
    double E = energy_;
    if (!std::isfinite(E))
    {
      const double vx = sc[E_COM_VELOCITY_AVERAGE], vy = sc[E_COM_VELOCITY_AVERAGE + 1], y = sc[E_COM + 1];
      E = c_.mass * (0.5 * (vx * vx + vy * vy) + c_.gravity * y);
    }
    const double dE = target_energy_ - E + energy_offset_;
    double tau[N_SEA] = {0.0, 0.0, 0.0, 0.0};
    bool stance_mask[N_SEA] = {false, false, false, false};
    double targets[3][N_SEA] = {};
    bool swing_mask[N_SEA] = {false, false, false, false};
    double alpha_star = NaN;
    double load_acc[N_SEA] = {0.0, 0.0, 0.0, 0.0};
    bool use_load_acc = false;
    const bool prim_stance = contacts_[prim].in_stance();
    if (prim_stance)
    {
      double t2[2], acc2[2];
      // RunningController._impact_rest_length
      const int ph = contacts_[prim].phase;
      if (c_.impact_rest_length > 0.0 && stage_ == 3 && (ph == 1 || ph == 2))
      {
        const double * sc0 = scal();
        const double * lg0 = leg(prim);
        const double want = std::hypot(sc0[E_COM] - lg0[L_FOOT_CONTACT], sc0[E_COM + 1] - lg0[L_FOOT_CONTACT + 1]) +
                            std::hypot(lg0[L_GRF_FILTERED], lg0[L_GRF_FILTERED + 1]) / c_.k0;
        rest_length_ = py_min(py_max(rest_length_, want), c_.rest_length + c_.impact_rest_length);
      }
      stance_step(prim, dE, t2, acc2);
      const double k = stance_out_[SO_STIFFNESS], k0 = c_.k0;
      stance_ticks_ += 1;
      stiffness_saturated_ += (k <= c_.k_lo * k0 * (1 + 1e-9) || k >= c_.k_hi * k0 * (1 - 1e-9)) ? 1 : 0;
      const int i = 2 * prim, j = 2 * prim + 1;
      tau[i] = t2[0];
      tau[j] = t2[1];
      stance_mask[i] = stance_mask[j] = true;
      if (c_.feedforward_desired)
      {
        use_load_acc = true;
        load_acc[i] = acc2[0];
        load_acc[j] = acc2[1];
      }
      if (!prepare_.valid)
        plan_prepare(sec, t, prepare_);
    }
    else
    {
      prepare_.valid = false;
      double L3[3], p3[3];
      alpha_star = primary_swing_targets(prim, t, L3, p3);
      set_targets(targets, swing_mask, prim, L3, p3);
    }
    if (prim_stance && prepare_.valid)
    {
      double p[2], v[2], a[2];
      prepare_.eval(t, p, v, a);
      double L3[3] = {p[0], v[0], a[0]};
      const double p3[3] = {p[1], v[1], a[1]};
      if (c_.prepare_follow && stage_ == 3)
      {
        // at least the stance leg's length minus the clearance (up to the maximum)
        const double * pl = leg(prim);
        const double follow = py_min(pl[L_LENGTH] - c_.prepare_clearance, c_.prepare_max_length);
        if (follow > L3[0])
        {
          L3[0] = follow;
          L3[1] = follow < c_.prepare_max_length ? pl[L_LENGTH_RATE] : 0.0;
          L3[2] = 0.0;
        }
      }
      set_targets(targets, swing_mask, sec, L3, p3);
    }
    else
    {
      const double * pl = leg(prim);
      const double phi_p = filter_step(pl[L_ANGLE]);
      const double pitch = sc[E_PITCH];
      double phi_s;
      if (c_.mirror == 0)
        phi_s = 2.0 * PI - phi_p;
      else if (c_.mirror == 1)
        phi_s = 2.0 * PI - 2.0 * pitch - phi_p;
      else
        phi_s = 2.0 * PI - (pitch + phi_p);
      const double Ls = c_.retraction_paper ? c_.retracted_length
                                            : clamp(pl[L_LENGTH] - c_.retraction_delta, c_.retraction_lo, c_.retraction_hi);
      const double rate = c_.mirror == 0 ? -pl[L_ANGLE_RATE] : 0.0;
      const double L3[3] = {Ls, 0.0, 0.0}, p3[3] = {phi_s, rate, 0.0};
      set_targets(targets, swing_mask, sec, L3, p3);
    }
    // actuators
    const double * vel = est_.data();
    double ang[N_SEA], rate[N_SEA], mv[N_SEA];
    const auto & fb = c_.feedback_segment ? c_.segment_ch : c_.motor_ch;
    for (int n = 0; n < N_SEA; ++n)
    {
      ang[n] = pos[fb[n]];
      rate[n] = vel[fb[n]];
      mv[n] = vel[c_.motor_ch[n]];
    }
    double u_swing[N_SEA];
    swing_.step(targets[0], targets[1], targets[2], ang, rate, swing_mask, nullptr, u_swing);
    const double * spr = spring();
    double des[N_SEA];
    for (int n = 0; n < N_SEA; ++n)
      des[n] = stance_mask[n] ? tau[n] : spr[n];
    double sea_out[SEA_LOOP_OUT];
    sea_.step(des, spr, mv, use_load_acc ? load_acc : nullptr, nullptr, sea_out);
    for (int n = 0; n < N_SEA; ++n)
      out[n] = stance_mask[n] ? sea_out[n] : u_swing[n];
    for (int k = 0; k < 2; ++k)
    {
      const int ch = c_.lateral_ch[k];
      const double u = c_.lat_kp * (c_.lat_target - pos[ch]) - c_.lat_kd * vel[ch];
      out[4 + k] = py_min(py_max(u, -c_.lat_max), c_.lat_max);
    }
    // signals (RunningController.step's order)
    double * g = signals_;
    g[G_TIME] = t;
    g[G_ENERGY] = E;
    g[G_ENERGY_ERROR] = dE;
    g[G_ENERGY_OFFSET] = energy_offset_;
    g[G_TARGET_ENERGY] = target_energy_;
    g[G_STAGE] = static_cast<double>(stage_);
    g[G_APEX_TIME] = apex_time_;
    g[G_ALPHA_STAR] = alpha_star;
    const double * pl = leg(prim);
    g[G_ALPHA] = std::atan2(sc[E_COM + 1] - pl[L_FOOT_CONTACT + 1], -(sc[E_COM] - pl[L_FOOT_CONTACT]));
    g[G_PRIMARY] = prim == 0 ? 0.0 : 1.0;
    if (prim_stance)
    {
      g[G_STIFFNESS] = stance_out_[SO_STIFFNESS];
      g[G_PITCH_ACC] = stance_out_[SO_PITCH_ACC];
      g[G_ROTATION] = stance_out_[SO_ROTATION];
      g[G_SATURATED] = stance_out_[SO_SATURATED];
      g[G_GRF_TARGET_X] = stance_out_[SO_GRF_TARGET];
      g[G_GRF_TARGET_Y] = stance_out_[SO_GRF_TARGET + 1];
    }
    else
    {
      g[G_STIFFNESS] = g[G_PITCH_ACC] = g[G_ROTATION] = NaN;
      g[G_SATURATED] = 0.0;
      g[G_GRF_TARGET_X] = g[G_GRF_TARGET_Y] = 0.0;
    }
    for (int s = 0; s < 2; ++s)
    {
      const double * lg = leg(s);
      double * o = g + G_SIDES + G_SIDE_FIELDS * s;
      o[GS_PHASE] = static_cast<double>(contacts_[s].phase);
      o[GS_ROLE] = s == prim ? 1.0 : 0.0;
      o[GS_GRF_EST] = lg[L_GRF_FILTERED];
      o[GS_GRF_EST + 1] = lg[L_GRF_FILTERED + 1];
      o[GS_LEG_LENGTH] = lg[L_LENGTH];
    }
    for (int n = 0; n < N_SEA; ++n)
    {
      g[G_ACTUATORS + 2 * n] = stance_mask[n] ? tau[n] : NaN;
      g[G_ACTUATORS + 2 * n + 1] = spr[n];
    }
    has_signals_ = true;
    for (int k = 0; k < RUN_SIGNALS; ++k)
      out[6 + k] = g[k];
  }

  std::vector<double> RunningControllerCore::state() const
  {
    // in the order of RUN_STATE_NAMES
    return {static_cast<double>(primary_), static_cast<double>(stage_), apex_time_, energy_offset_,
            target_energy_, energy_, takeoff_time_, energy_apex_, takeoff_vx_, takeoff_vy_, takeoff_height_,
            start_time_, accelerate_from_, static_cast<double>(strides_at_speed_), last_stance_duration_,
            static_cast<double>(stance_ticks_), static_cast<double>(stiffness_saturated_),
            static_cast<double>(rebounds_), rest_length_};
  }

  const char * const RUN_STATE_NAMES[RUN_STATE] = {
    "primary", "stage", "apex_time", "energy_offset", "target_energy", "energy", "takeoff_time",
    "energy_apex_time", "takeoff_vx", "takeoff_vy", "takeoff_height", "start_time", "accelerate_from",
    "strides_at_speed", "last_stance_duration", "stance_ticks", "saturated_ticks", "rebounds", "rest_length"};

  const char * const RUN_SIGNAL_NAMES[RUN_SIGNALS] = {
    "time", "energy", "energy_error", "energy_offset", "target_energy", "stage", "apex_time", "alpha_star",
    "alpha", "primary", "stiffness", "pitch_acceleration_target", "rotation", "saturated", "grf_target.x",
    "grf_target.y", "left.phase", "left.role", "left.grf_est.x", "left.grf_est.y", "left.leg_length",
    "right.phase", "right.role", "right.grf_est.x", "right.grf_est.y", "right.leg_length",
    "left_front.tau_star", "left_front.tau_meas", "left_back.tau_star", "left_back.tau_meas",
    "right_front.tau_star", "right_front.tau_meas", "right_back.tau_star", "right_back.tau_meas"};

  const Field RUN_STANCE_FIELDS[12] = {
    {"grf_spring", SO_GRF_SPRING, 2, 0},      {"stiffness", SO_STIFFNESS, 1, 0},
    {"grf_target", SO_GRF_TARGET, 2, 0},      {"pitch_acceleration", SO_PITCH_ACC, 1, 0},
    {"rotation", SO_ROTATION, 1, 0},          {"virtual_length", SO_LV, 1, 0},
    {"virtual_length_rate", SO_LV_RATE, 1, 0}, {"tau_unconstrained", SO_TAU_UNC, 2, 0},
    {"tau", SO_TAU, 2, 0},                    {"grf_achieved", SO_GRF_ACHIEVED, 2, 0},
    {"saturated", SO_SATURATED, 1, 0},        {"segment_accelerations", SO_SEG_ACC, 2, 0}};
} // namespace atrias_core
