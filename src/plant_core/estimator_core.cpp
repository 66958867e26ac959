// StateEstimator.update / reset / _compute in one call: a line-by-line port of
// atrias_pin/control/estimation.py (read StateEstimator._compute first; the expressions keep its
// order). The kinematics are EstimatorCore's.
#include "estimator_core.hpp"

#include <cmath>
#include <stdexcept>

namespace atrias_core
{
  namespace
  {
    constexpr double TWO_PI = 2.0 * M_PI;

    // LowPass one entry
    inline double low_pass(const Biquad & f, double u, double & x1, double & x2, double & y1, double & y2)
    {
      return f.step(u, x1, x2, y1, y2);
    }
  } // namespace

  StateEstimatorCore::StateEstimatorCore(const std::string & model_text, int root_joint, int left_foot,
                                         int right_foot, const StateEstimatorConfig & config)
  : kin_(model_text, root_joint, left_foot, right_foot)
  , c_(config)
  {
    nq_ = kin_.nv(); // the closed-loop model's coordinates are all revolute: nq = nv
    if (static_cast<int>(c_.A.size()) != nq_ * N_ENC)
      throw std::invalid_argument("StateEstimatorCore: A must be nq x 13");
    if (c_.samples < 1 || !(c_.dt > 0.0))
      throw std::invalid_argument("StateEstimatorCore: samples >= 1 and dt > 0 expected");
    auto channel = [](int ch) {
      if (ch < 0 || ch >= N_ENC)
        throw std::invalid_argument("StateEstimatorCore: encoder channel out of range");
    };
    for (int i = 0; i < N_ENC; ++i)
      channel(c_.perm[i]);
    for (int i = 0; i < N_SEA; ++i)
    {
      channel(c_.motor_ch[i]);
      channel(c_.segment_ch[i]);
    }
    for (int s = 0; s < 2; ++s)
    {
      channel(c_.leg_front[s]);
      channel(c_.leg_back[s]);
      if (c_.leg_sea[s] < 0 || c_.leg_sea[s] + 1 >= N_SEA)
        throw std::invalid_argument("StateEstimatorCore: SEA index out of range");
    }
    channel(c_.pitch_ch);
    ring_.assign(2 * static_cast<size_t>(c_.samples), 0.0);
    q_.assign(nq_, 0.0);
    v_.assign(nq_, 0.0);
    kin_out_.assign(ESTIMATOR_OUT, 0.0);
  }

  int StateEstimatorCore::nq() const
  {
    return nq_;
  }

  int StateEstimatorCore::out_size() const
  {
    return N_ENC + 2 * nq_ + N_SEA + 2 + 6 + 2 * EST_LEG + EST_AUX;
  }

  void StateEstimatorCore::reset(const double * pos, const double * vel, const double * torques, double * out)
  {
    have_angle_ = false;
    for (int i = 0; i < N_ENC; ++i)
    {
      prev_[i] = pos[i];
      vx1_[i] = vx2_[i] = vy1_[i] = vy2_[i] = vel[i];
      out[i] = vel[i];
    }
    kinematics(pos, vel, torques, out);
    pending_ = PENDING_RESET;
  }

  void StateEstimatorCore::update(const double * pos, const double * torques, double * out)
  {
    if (!started_)
      throw std::logic_error("StateEstimatorCore: update before reset");
    // VelocityEstimator: backward difference, then the low-pass
    for (int i = 0; i < N_ENC; ++i)
    {
      const double raw = (pos[i] - prev_[i]) / c_.dt;
      prev_[i] = pos[i];
      out[i] = low_pass(c_.velocity, raw, vx1_[i], vx2_[i], vy1_[i], vy2_[i]);
    }
    kinematics(pos, out, torques, out);
    pending_ = PENDING_UPDATE;
  }

  void StateEstimatorCore::finish(double * out, const double * norms)
  {
    if (pending_ == PENDING_NONE)
      throw std::logic_error("StateEstimatorCore: finish without a reset or update before it");
    const bool resetting = pending_ == PENDING_RESET;
    pending_ = PENDING_NONE;
    derive(out, norms);
    const int base = N_ENC + 2 * nq_;
    double * com_velocity = out + base + N_SEA + 4;
    double * average = com_velocity + 2;
    if (resetting)
    {
      for (int s = 0; s < 2; ++s)
      {
        double * leg = out + base + N_SEA + 8 + EST_LEG * s;
        for (int k = 0; k < 2; ++k)
        {
          const double g = leg[13 + k];
          gx1_[s][k] = gx2_[s][k] = gy1_[s][k] = gy2_[s][k] = g;
          leg[15 + k] = g; // grf_filtered = grf
        }
      }
      // MovingAverage.reset(com_velocity): the buffer full of it, the total samples times it
      for (int j = 0; j < c_.samples; ++j)
      {
        ring_[2 * j] = com_velocity[0];
        ring_[2 * j + 1] = com_velocity[1];
      }
      total_[0] = com_velocity[0] * c_.samples;
      total_[1] = com_velocity[1] * c_.samples;
      index_ = 0;
      average[0] = com_velocity[0];
      average[1] = com_velocity[1];
      started_ = true;
      return;
    }
    for (int s = 0; s < 2; ++s)
    {
      double * leg = out + base + N_SEA + 8 + EST_LEG * s;
      for (int k = 0; k < 2; ++k)
        leg[15 + k] = low_pass(c_.grf, leg[13 + k], gx1_[s][k], gx2_[s][k], gy1_[s][k], gy2_[s][k]);
    }
    // MovingAverage (its pair path): running sum, re-summed over the buffer once per window
    const int i = index_;
    double t0 = total_[0] + (com_velocity[0] - ring_[2 * i]);
    double t1 = total_[1] + (com_velocity[1] - ring_[2 * i + 1]);
    ring_[2 * i] = com_velocity[0];
    ring_[2 * i + 1] = com_velocity[1];
    int next = i + 1;
    if (next == c_.samples)
    {
      next = 0;
      t0 = ring_[0];
      t1 = ring_[1];
      for (int j = 1; j < c_.samples; ++j)
      {
        t0 += ring_[2 * j];
        t1 += ring_[2 * j + 1];
      }
    }
    total_[0] = t0;
    total_[1] = t1;
    index_ = next;
    average[0] = t0 / c_.samples;
    average[1] = t1 / c_.samples;
  }

  void StateEstimatorCore::kinematics(const double * pos, const double * vel, const double * torques, double * out)
  {
    const int nq = nq_;
    double * q = out + N_ENC;
    double * v = q + nq;
    double * taus = v + nq;
    double * scal = taus + N_SEA; // torso pitch, rate, com (2), com velocity (2), average (2)
    for (int r = 0; r < nq; ++r)
    {
      const double * row = c_.A.data() + static_cast<size_t>(r) * N_ENC;
      double sq = 0.0, sv = 0.0;
      for (int k = 0; k < N_ENC; ++k)
      {
        sq += row[k] * pos[c_.perm[k]];
        sv += row[k] * vel[c_.perm[k]];
      }
      q[r] = sq;
      v[r] = sv;
    }
    for (int i = 0; i < N_SEA; ++i)
      taus[i] = torques != nullptr ? torques[i] : c_.k_sea[i] * (pos[c_.motor_ch[i]] - pos[c_.segment_ch[i]]);
    scal[0] = pos[c_.pitch_ch];
    scal[1] = vel[c_.pitch_ch];
    kin_.compute(q, v, kin_out_.data());
    const double * kin = kin_out_.data();
    // the arguments of the three angles about the boom post (COM, left foot, right foot)
    double * aux = out + out_size() - EST_AUX;
    for (int k = 0; k < 3; ++k)
    {
      aux[k] = kin[6 * k];
      aux[3 + k] = -kin[6 * k + 1];
      aux[6 + k] = std::atan2(aux[k], aux[3 + k]); // the caller may overwrite them (numpy's atan2)
    }
  }

  void StateEstimatorCore::derive(double * out, const double * norms)
  {
    const int nq = nq_;
    const double * pos = prev_; // this tick's positions
    const double * vel = out;
    const double * taus = out + N_ENC + 2 * nq;
    double * scal = out + N_ENC + 2 * nq + N_SEA;
    const double * aux = out + out_size() - EST_AUX;
    const double * kin = kin_out_.data();
    const double th = scal[0];
    const double cx = kin[0], cy = kin[1], cz = kin[2], vcx = kin[3], vcy = kin[4], vcz = kin[5];
    const double R = c_.R;
    double ang = aux[6];
    const double r2 = cx * cx + cy * cy;
    if (have_angle_)
      ang += TWO_PI * std::nearbyint((com_angle_ - ang) / TWO_PI); // round half to even, as Python's round
    com_angle_ = ang;
    have_angle_ = true;
    const double com_x = R * ang;
    scal[2] = com_x;
    scal[3] = cz;
    scal[4] = R * ((-cy / r2) * vcx + (cx / r2) * vcy);
    scal[5] = vcz;
    const double c_norm = norms[0];
    const double ls = c_.ls;
    for (int n = 0; n < 2; ++n)
    {
      double * leg = scal + 8 + EST_LEG * n;
      const int i_f = c_.leg_front[n], i_b = c_.leg_back[n], k_front = c_.leg_sea[n];
      const double tf = pos[i_f], tb = pos[i_b];
      const double dtf = vel[i_f], dtb = vel[i_b];
      const double rho = tb - tf;
      const double half = 0.5 * rho;
      const double s_half = std::sin(half);
      const double w = 2.0 * ls * s_half;
      const double L = 2.0 * ls * std::cos(half);
      const double phi = 0.5 * (tf + tb);
      const double g = th + phi;
      const double t_f = taus[k_front], t_b = taus[k_front + 1];
      const double force = (t_f - t_b) / w;
      leg[0] = tf;
      leg[1] = tb;
      leg[2] = L;
      leg[3] = phi;
      leg[4] = g;
      leg[5] = rho;
      leg[6] = -ls * s_half * (dtb - dtf);
      leg[7] = 0.5 * (dtf + dtb);
      leg[8] = t_f;
      leg[9] = t_b;
      leg[10] = force;
      leg[11] = t_f + t_b;
      const double sin_g = std::sin(g), cos_g = std::cos(g);
      leg[13] = -force * sin_g;
      leg[14] = -force * cos_g;
      // statics_grf: F = -J^-T tau
      {
        const double a = th + tf, b = th + tb;
        const double j11 = ls * std::cos(a), j12 = ls * std::cos(b), j21 = -ls * std::sin(a),
                     j22 = -ls * std::sin(b);
        const double det = j11 * j22 - j12 * j21;
        leg[17] = -(j22 * t_f - j21 * t_b) / det;
        leg[18] = -(-j12 * t_f + j11 * t_b) / det;
      }
      const double * p = kin + 6 + 6 * n;
      const double px = p[0], py = p[1], pz = p[2], pvx = p[3], pvy = p[4], pvz = p[5];
      const double p2 = px * px + py * py;
      const double a2 = ang + std::remainder(aux[7 + n] - ang, TWO_PI);
      const double foot_x = R * a2;
      leg[19] = foot_x;
      leg[20] = pz;
      leg[21] = R * ((-py / p2) * pvx + (px / p2) * pvy);
      leg[22] = pvz;
      leg[23] = foot_x;
      leg[24] = pz - c_.foot_radius;
      const double lever = norms[1 + n] / c_norm;
      leg[12] = lever;
      leg[25] = com_x - (foot_x - L * (sin_g / lever));
      leg[26] = cz - (pz - L * cos_g);
    }
  }
} // namespace atrias_core
