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
    return N_ENC + 2 * nq_ + N_SEA + E_LEGS + 2 * EST_LEG + EST_AUX;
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

  void StateEstimatorCore::finish(double * out)
  {
    if (pending_ == PENDING_NONE)
      throw std::logic_error("StateEstimatorCore: finish without a reset or update before it");
    const bool resetting = pending_ == PENDING_RESET;
    pending_ = PENDING_NONE;
    derive(out);
    const int base = N_ENC + 2 * nq_;
    double * com_velocity = out + base + N_SEA + E_COM_VELOCITY;
    double * average = out + base + N_SEA + E_COM_VELOCITY_AVERAGE;
    if (resetting)
    {
      for (int s = 0; s < 2; ++s)
      {
        double * leg = out + base + N_SEA + E_LEGS + EST_LEG * s;
        for (int k = 0; k < 2; ++k)
        {
          const double g = leg[L_GRF + k];
          gx1_[s][k] = gx2_[s][k] = gy1_[s][k] = gy2_[s][k] = g;
          leg[L_GRF_FILTERED + k] = g; // grf_filtered = grf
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
      double * leg = out + base + N_SEA + E_LEGS + EST_LEG * s;
      for (int k = 0; k < 2; ++k)
        leg[L_GRF_FILTERED + k] = low_pass(c_.grf, leg[L_GRF + k], gx1_[s][k], gx2_[s][k], gy1_[s][k], gy2_[s][k]);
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
    scal[E_PITCH] = pos[c_.pitch_ch];
    scal[E_PITCH_RATE] = vel[c_.pitch_ch];
    kin_.compute(q, v, kin_out_.data());
    const double * kin = kin_out_.data();
    // the arguments of the three angles about the boom post (COM, left foot, right foot)
    double * aux = out + out_size() - EST_AUX;
    for (int k = 0; k < 3; ++k)
    {
      aux[k] = kin[6 * k];
      aux[3 + k] = -kin[6 * k + 1];
      aux[6 + k] = std::atan2(aux[k], aux[3 + k]);
    }
  }

  void StateEstimatorCore::derive(double * out)
  {
    const int nq = nq_;
    const double * pos = prev_; // this tick's positions
    const double * vel = out;
    const double * taus = out + N_ENC + 2 * nq;
    double * scal = out + N_ENC + 2 * nq + N_SEA;
    const double * aux = out + out_size() - EST_AUX;
    const double * kin = kin_out_.data();
    // |(x, y)| of the COM and the feet (their distances from the boom post)
    const double norms[3] = {std::hypot(aux[0], aux[3]), std::hypot(aux[1], aux[4]), std::hypot(aux[2], aux[5])};
    const double th = scal[E_PITCH];
    const double cx = kin[0], cy = kin[1], cz = kin[2], vcx = kin[3], vcy = kin[4], vcz = kin[5];
    const double R = c_.R;
    double ang = aux[6];
    const double r2 = cx * cx + cy * cy;
    if (have_angle_)
      ang += TWO_PI * std::nearbyint((com_angle_ - ang) / TWO_PI); // round half to even, as Python's round
    com_angle_ = ang;
    have_angle_ = true;
    const double com_x = R * ang;
    scal[E_COM] = com_x;
    scal[E_COM + 1] = cz;
    scal[E_COM_VELOCITY] = R * ((-cy / r2) * vcx + (cx / r2) * vcy);
    scal[E_COM_VELOCITY + 1] = vcz;
    const double c_norm = norms[0];
    const double ls = c_.ls;
    for (int n = 0; n < 2; ++n)
    {
      double * leg = scal + E_LEGS + EST_LEG * n;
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
      leg[L_THETA_FRONT] = tf;
      leg[L_THETA_BACK] = tb;
      leg[L_LENGTH] = L;
      leg[L_ANGLE] = phi;
      leg[L_ANGLE_GLOBAL] = g;
      leg[L_SPLAY] = rho;
      leg[L_LENGTH_RATE] = -ls * s_half * (dtb - dtf);
      leg[L_ANGLE_RATE] = 0.5 * (dtf + dtb);
      leg[L_SPRING_FRONT] = t_f;
      leg[L_SPRING_BACK] = t_b;
      leg[L_FORCE] = force;
      leg[L_HIP_TORQUE] = t_f + t_b;
      const double sin_g = std::sin(g), cos_g = std::cos(g);
      leg[L_GRF] = -force * sin_g;
      leg[L_GRF + 1] = -force * cos_g;
      // statics_grf: F = -J^-T tau
      {
        const double a = th + tf, b = th + tb;
        const double j11 = ls * std::cos(a), j12 = ls * std::cos(b), j21 = -ls * std::sin(a),
                     j22 = -ls * std::sin(b);
        const double det = j11 * j22 - j12 * j21;
        leg[L_GRF_STATICS] = -(j22 * t_f - j21 * t_b) / det;
        leg[L_GRF_STATICS + 1] = -(-j12 * t_f + j11 * t_b) / det;
      }
      const double * p = kin + 6 + 6 * n;
      const double px = p[0], py = p[1], pz = p[2], pvx = p[3], pvy = p[4], pvz = p[5];
      const double p2 = px * px + py * py;
      const double a2 = ang + std::remainder(aux[7 + n] - ang, TWO_PI);
      const double foot_x = R * a2;
      leg[L_FOOT] = foot_x;
      leg[L_FOOT + 1] = pz;
      leg[L_FOOT_VELOCITY] = R * ((-py / p2) * pvx + (px / p2) * pvy);
      leg[L_FOOT_VELOCITY + 1] = pvz;
      leg[L_FOOT_CONTACT] = foot_x;
      leg[L_FOOT_CONTACT + 1] = pz - c_.foot_radius;
      const double lever = norms[1 + n] / c_norm;
      leg[L_LEVER] = lever;
      leg[L_COM_OFFSET] = com_x - (foot_x - L * (sin_g / lever));
      leg[L_COM_OFFSET + 1] = cz - (pz - L * cos_g);
    }
  }

  const Field EST_SCALAR_FIELDS[5] = {{"torso_pitch", E_PITCH, 1, 0},
                                      {"torso_pitch_rate", E_PITCH_RATE, 1, 0},
                                      {"com", E_COM, 2, 0},
                                      {"com_velocity", E_COM_VELOCITY, 2, 0},
                                      {"com_velocity_average", E_COM_VELOCITY_AVERAGE, 2, 0}};
  const Field EST_LEG_FIELDS[20] = {
    {"theta_front", L_THETA_FRONT, 1, 0},   {"theta_back", L_THETA_BACK, 1, 0},
    {"leg_length", L_LENGTH, 1, 0},          {"leg_angle", L_ANGLE, 1, 0},
    {"leg_angle_global", L_ANGLE_GLOBAL, 1, 0}, {"splay", L_SPLAY, 1, 0},
    {"leg_length_rate", L_LENGTH_RATE, 1, 0}, {"leg_angle_rate", L_ANGLE_RATE, 1, 0},
    {"spring_torque_front", L_SPRING_FRONT, 1, 0}, {"spring_torque_back", L_SPRING_BACK, 1, 0},
    {"leg_force", L_FORCE, 1, 0},            {"hip_torque", L_HIP_TORQUE, 1, 0},
    {"lever", L_LEVER, 1, 0},                {"grf", L_GRF, 2, 0},
    {"grf_filtered", L_GRF_FILTERED, 2, 0},  {"grf_statics", L_GRF_STATICS, 2, 0},
    {"foot", L_FOOT, 2, 0},                  {"foot_velocity", L_FOOT_VELOCITY, 2, 0},
    {"foot_contact", L_FOOT_CONTACT, 2, 0},  {"com_offset", L_COM_OFFSET, 2, 0}};

  std::vector<NamedField> estimate_layout(int nq)
  {
    std::vector<NamedField> out = {{"velocities", 0, N_ENC}, {"q", N_ENC, nq}, {"v", N_ENC + nq, nq},
                                   {"spring_torques", N_ENC + 2 * nq, N_SEA}};
    const int base = N_ENC + 2 * nq + N_SEA;
    for (const Field & f : EST_SCALAR_FIELDS)
      out.push_back({f.name, base + f.offset, f.size()});
    const char * sides[2] = {"left.", "right."};
    for (int s = 0; s < 2; ++s)
      for (const Field & f : EST_LEG_FIELDS)
        out.push_back({std::string(sides[s]) + f.name, base + E_LEGS + EST_LEG * s + f.offset, f.size()});
    return out;
  }
} // namespace atrias_core
