// The plant's force laws without the multibody part: ground contact, motor current, terrain.
// Line-by-line ports of atrias_pin/sim/ground.py (contact_force, step_depth), atrias_pin/sim/actuators.py
// (_drive_one) and atrias_pin/sim/terrain.py (height); the Python comments are not repeated.
#include "plant_core.hpp"
#include "py_numerics.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

namespace atrias_core
{


  ContactForce contact_force(
    const GroundParams & params, int mode, const double * anchor, const Vec3 & p, const Vec3 & v,
    double ground_height, bool band, const double * depth, double depth_slope, double share,
    bool & excess)
  {
    ContactForce out;
    excess = false;
    const double d = depth == nullptr ? ground_height - p[2] : *depth;
    out.penetration = d;
    if (d <= 0.0)
      return out;
    const double kn = params.normal_stiffness, vmax = params.normal_vmax;
    const double ddot = -v[2];
    const double fn = kn * d * (1.0 + ddot / vmax);
    if (fn <= 0.0)
      return out;
    const double dfn_dpz = -kn * (1.0 + ddot / vmax) * depth_slope;
    const double dfn_dvz = -kn * d / vmax;
    out.force << 0.0, 0.0, fn;
    out.dF_dp(2, 2) = dfn_dpz;
    out.dF_dv(2, 2) = dfn_dvz;
    const double vt0 = v[0], vt1 = v[1];
    if (mode == STICK)
    {
      const double kt = params.tangential_stiffness, vt_max = params.tangential_vmax;
      const double ks = kt * share;
      const double disp0 = p[0] - anchor[0], disp1 = p[1] - anchor[1];
      const double ft0 = -ks * disp0 - ks * std::abs(disp0) * vt0 / vt_max;
      const double ft1 = -ks * disp1 - ks * std::abs(disp1) * vt1 / vt_max;
      out.force[0] = ft0;
      out.force[1] = ft1;
      out.dF_dp(0, 0) = -ks - ks * np_sign(disp0) * vt0 / vt_max;
      out.dF_dp(1, 1) = -ks - ks * np_sign(disp1) * vt1 / vt_max;
      out.dF_dv(0, 0) = -ks * std::abs(disp0) / vt_max;
      out.dF_dv(1, 1) = -ks * std::abs(disp1) / vt_max;
      excess = std::hypot(ft0, ft1) > params.mu_stick * fn;
      return out;
    }
    const double speed = std::hypot(vt0, vt1);
    const double reg = 0.5 * params.v_limit;
    const double mu = params.mu_slide;
    double dir[2];
    if (band || speed < reg)
    {
      dir[0] = vt0 / reg;
      dir[1] = vt1 / reg;
      for (int r = 0; r < 2; ++r)
        for (int c = 0; c < 2; ++c)
          out.dF_dv(r, c) = -mu * fn * (r == c ? 1.0 : 0.0) / reg;
    }
    else
    {
      dir[0] = vt0 / speed;
      dir[1] = vt1 / speed;
      for (int r = 0; r < 2; ++r)
        for (int c = 0; c < 2; ++c)
          out.dF_dv(r, c) = -mu * fn * ((r == c ? 1.0 : 0.0) - dir[r] * dir[c]) / speed;
    }
    for (int r = 0; r < 2; ++r)
    {
      out.force[r] = -mu * fn * dir[r];
      out.dF_dv(r, 2) = -mu * dir[r] * dfn_dvz;
      out.dF_dp(r, 2) = -mu * dir[r] * dfn_dpz;
    }
    return out;
  }

  std::array<double, 2> step_depth(double d_start, double d_avg)
  {
    const double d_end = 2.0 * d_avg - d_start;
    if (d_start >= 0.0 && d_end >= 0.0)
      return {d_avg, 1.0};
    if (d_start <= 0.0 && d_end <= 0.0)
      return {py_min(d_avg, 0.0), 0.0};
    const double span = d_end - d_start;
    if (d_end > 0.0)
      return {d_end * d_end / (2.0 * span), d_end * (d_end - 2.0 * d_start) / (span * span)};
    return {d_start * d_start / (-2.0 * span), d_start * d_start / (span * span)};
  }

  enum Regime : int
  {
    UNSAT = 0,
    SATP = 1,
    SATN = -1,
    CLAMP = 2,
    OPEN = 3
  };

  std::array<double, 4> drive_one(
    double i, double i_cmd, double emf, double dt, double R, double L, double wc, double vbus,
    double imax, bool current_mode)
  {
    const double inf = std::numeric_limits<double>::infinity();
    const double lwc = L * wc;
    const double lam_rl = R / L;
    const double v_open = py_min(py_max(R * i_cmd, -vbus), vbus);
    int regime;
    if (current_mode)
    {
      const double vd = R * i + emf + lwc * (i_cmd - i);
      if (-vbus <= vd && vd <= vbus)
      {
        const double vf = R * i_cmd + emf;
        if (-vbus <= vf && vf <= vbus)
        {
          const double e = std::exp(-wc * dt);
          const double avg = i_cmd + (i - i_cmd) * (1.0 - e) / (wc * dt);
          return {i_cmd + (i - i_cmd) * e, avg, (R - lwc) * avg + emf + lwc * i_cmd, 0.0};
        }
        regime = UNSAT;
      }
      else
        regime = vd > vbus ? SATP : SATN;
    }
    else
      regime = OPEN;
    if (regime != UNSAT && std::abs(i) >= imax)
    {
      const double vs = regime == SATP ? vbus : (regime == SATN ? -vbus : v_open);
      if ((vs - emf - R * i) * i > 0)
      {
        regime = CLAMP;
        i = std::copysign(imax, i);
      }
    }
    double t_left = dt;
    double int_i = 0.0, int_v = 0.0, dint = 0.0;
    double c = 0.0;
    for (int it = 0; it < 6; ++it)
    {
      if (t_left <= 0.0)
        break;
      if (regime == CLAMP)
      {
        int_i += i * t_left;
        int_v += py_min(py_max(R * i + emf, -vbus), vbus) * t_left;
        break;
      }
      double t_exit = inf;
      int nxt = regime;
      double lam, i_inf, vs;
      if (regime == UNSAT)
      {
        lam = wc;
        i_inf = i_cmd;
        vs = 0.0;
        const double vf = R * i_cmd + emf;
        if (vf > vbus || vf < -vbus)
        {
          const double s = vf > 0 ? vbus : -vbus;
          const double va = R * i + emf + lwc * (i_cmd - i);
          const double r = (va - vf) / (s - vf);
          t_exit = r > 1.0 ? std::log(r) / wc : 0.0;
          nxt = vf > 0 ? SATP : SATN;
        }
      }
      else
      {
        vs = regime == SATP ? vbus : (regime == SATN ? -vbus : v_open);
        lam = lam_rl;
        i_inf = (vs - emf) / R;
        const double den = i - i_inf;
        if (regime != OPEN && den != 0.0)
        {
          const double i_b = (vs - emf - lwc * i_cmd) / (R - lwc);
          const double r = (i_b - i_inf) / den;
          if (0.0 < r && r < 1.0)
          {
            t_exit = -std::log(r) / lam;
            nxt = UNSAT;
          }
        }
        if (std::abs(i_inf) > imax && den != 0.0)
        {
          c = std::copysign(imax, i_inf);
          const double r = (c - i_inf) / den;
          if (0.0 < r && r <= 1.0)
          {
            const double t = -std::log(r) / lam;
            if (t < t_exit)
            {
              t_exit = t;
              nxt = CLAMP;
            }
          }
        }
      }
      if (it == 5)
        t_exit = inf;
      const double h = t_exit < t_left ? t_exit : t_left;
      const double e = std::exp(-lam * h);
      const double seg = i_inf * h + (i - i_inf) * (1.0 - e) / lam;
      int_i += seg;
      if (regime == UNSAT)
        int_v += (R - lwc) * seg + (emf + lwc * i_cmd) * h;
      else
      {
        int_v += vs * h;
        dint -= (h - (1.0 - e) / lam) / R;
      }
      i = i_inf + (i - i_inf) * e;
      if (t_exit <= t_left)
      {
        regime = nxt;
        t_left -= h;
        if (nxt == CLAMP)
          i = c;
      }
      else
        t_left = 0.0;
    }
    i = py_min(py_max(i, -imax), imax);
    const double avg = py_min(py_max(int_i / dt, -imax), imax);
    return {i, avg, int_v / dt, dint / dt};
  }

  std::array<double, 2> friction_one(double w, double brk, double cou, double visc, double ws,
                                     double wl)
  {
    const double e = std::exp(-std::abs(w) / ws);
    const double level = cou + (brk - cou) * e;
    const double th = std::tanh(w / wl);
    const double dlevel = -(brk - cou) * e * (w > 0 ? 1.0 : (w < 0 ? -1.0 : 0.0)) / ws;
    return {-(level * th + visc * w), -(dlevel * th + level * (1.0 - th * th) / wl + visc)};
  }


  double Terrain::height(double x) const
  {
    if (flat)
      return flat_height;
    double xa = x;
    if (periodic)
      xa = xs[0] + np_mod(xa - xs[0], period);
    // np.clip(np.searchsorted(xs, xa, side="right") - 1, 0, len(hs) - 1)
    long idx = static_cast<long>(std::upper_bound(xs.begin(), xs.end(), xa) - xs.begin()) - 1;
    idx = std::min(std::max(idx, 0L), static_cast<long>(hs.size()) - 1);
    return hs[static_cast<size_t>(idx)];
  }

} // namespace atrias_core
