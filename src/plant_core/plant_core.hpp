// The compiled plant core: one plant step of atrias_pin.sim.plant.Plant in C++.
//
// Every law here is a line-by-line port of the Python reference, which stays the executable
// specification:
//   atrias_pin/sim/plant.py      Plant.step_python, Plant._solve_contacts, contact_substeps,
//                                Plant._stops, Plant._apply_stops, Plant._rolling
//   atrias_pin/sim/ground.py     contact_force, step_depth
//   atrias_pin/sim/actuators.py  _drive_one, SeaActuators.forces / _friction_torques / advance
//   atrias_pin/sim/terrain.py    FlatTerrain.height, PiecewiseTerrain.height
// The Python wrapper atrias_pin/sim/compiled.py configures a PlantCore from a Python Plant and
// copies nothing per step: the state arrays are updated in place.
//
// This header keeps Pinocchio out (the multibody model lives behind a pointer), so that the
// bindings compile without Pinocchio's headers.
#pragma once

#include <Eigen/Core>

#include <array>
#include <memory>
#include <string>
#include <vector>

namespace atrias_core
{

  using Vec = Eigen::VectorXd;
  using Mat = Eigen::MatrixXd;
  using Vec3 = Eigen::Vector3d;
  using Mat3 = Eigen::Matrix3d;

  // contact modes: the strings "none", "stick", "slip" of atrias_pin.sim.ground
  enum ContactMode : int
  {
    NONE = 0,
    STICK = 1,
    SLIP = 2
  };

  struct GroundParams
  {
    double normal_stiffness = 0, normal_vmax = 1, tangential_stiffness = 0, tangential_vmax = 1;
    double mu_stick = 0, mu_slide = 0, v_limit = 0;
  };

  // one foot's contact state (ground.FootContact): the anchor is meaningful when mode != NONE
  struct FootContact
  {
    int mode = NONE;
    double anchor[2] = {0.0, 0.0};
    bool reanchored = false; // evaluate_contact set a new anchor (Python: a new array)
  };

  // ground.ContactForce
  struct ContactForce
  {
    Vec3 force = Vec3::Zero();
    Mat3 dF_dp = Mat3::Zero();
    Mat3 dF_dv = Mat3::Zero();
    double penetration = 0.0;
  };

  // ground.contact_force: the law at one state (no transitions); depth null: ground_height - p_z.
  // `excess`: sticking beyond mu_stick F_n
  ContactForce contact_force(
    const GroundParams & params, int mode, const double * anchor, const Vec3 & point,
    const Vec3 & velocity, double ground_height, bool band, const double * depth,
    double depth_slope, double share, bool & excess);

  // ground.step_depth: (mean positive penetration over a step, its derivative w.r.t. d_avg)
  std::array<double, 2> step_depth(double d_start, double d_avg);

  // actuators._drive_one: (i_end, i_avg, v_avg, di_avg/demf)
  std::array<double, 4> drive_one(
    double i, double i_cmd, double emf, double dt, double R, double L, double wc, double vbus,
    double imax, bool current_mode);

  // SeaActuators._friction_torques for one rotor speed w: (tau, d tau / d w)
  std::array<double, 2> friction_one(double w, double brk, double cou, double visc, double ws,
                                     double wl);

  // terrain: FlatTerrain (no breakpoints) or PiecewiseTerrain (x_starts, heights, period or none)
  struct Terrain
  {
    bool flat = true;
    double flat_height = 0.0;
    std::vector<double> xs, hs;
    bool periodic = false;
    double period = 0.0;
    double height(double x) const;
  };

  // SeaActuators (ACTUATORS order: left_front, left_back, right_front, right_back, left_abduction,
  // right_abduction; the first four are the sagittal SEAs)
  struct SeaParams
  {
    std::array<int, 4> rotor_v{}, rotor_q{}, segment_v{}, segment_q{};
    std::array<int, 6> out_v{};
    std::array<double, 6> R{}, L{}, torque_per_amp{}, emf_per_speed{}, current_limit{};
    std::array<double, 4> k{};
    double b = 0.0;
    // friction: breakaway, coulomb, viscous, stribeck speed, linear speed
    double brk = 0, cou = 0, visc = 0, ws = 1, wl = 1;
    double bandwidth = 0.0, bus = 0.0;
    bool current_mode = true;
    Mat K, D0; // nv x nv, constant
  };

  // the actuator state SeaActuators keeps in PlantState.actuator (6 values each)
  struct SeaState
  {
    double * current = nullptr;
    double * voltage = nullptr;
    double * current_command = nullptr;
    double * motor_torque = nullptr;
  };

  // actuator forces handed in from Python (any other actuator model): tau (nv), K, D (nv x nv,
  // row-major, or null)
  struct ExternalForces
  {
    const double * tau = nullptr;
    const double * K = nullptr;
    const double * D = nullptr;
  };

  // what Plant.last holds for one foot after a step
  struct FootReport
  {
    ContactForce applied; // the force the step applied (the law linearised at the averaging point)
    double height = 0.0;  // terrain height under the contact point
    Vec3 point = Vec3::Zero();
    Vec3 velocity = Vec3::Zero();
  };

  // outcome of step_n; code: 0 ok, 1 non-finite state, 2 a hard stop penetrated too far,
  // 3 non-finite actuator command (checked before the first substep, nothing changed),
  // 4 (external actuators only) the step needs `value` substeps (nothing changed: the caller
  // steps dt / value with refine off)
  struct StepResult
  {
    int code = 0;
    int steps = 0;       // substeps completed (the failing one included)
    int stop = -1;       // the stop that failed (code 2)
    double value = 0.0;  // its penetration (rad)
  };

  enum ActuatorKind : int
  {
    ACT_NONE = 0,     // no actuator forces
    ACT_IDEAL = 1,    // IdealActuators / IdealSources: tau = map @ command
    ACT_SEA = 2,      // SeaActuators
    ACT_EXTERNAL = 3  // forces computed in Python for each step (step_n with n = 1)
  };

  class PlantCore
  {
  public:
    // `model_text`: pinocchio.Model.saveToString() of the Python plant's own model
    explicit PlantCore(const std::string & model_text);
    ~PlantCore();
    PlantCore(const PlantCore &) = delete;
    PlantCore & operator=(const PlantCore &) = delete;

    int nv() const;
    int nq() const;

    // ---------------------------------------------------------------- configuration
    bool midpoint = true;
    bool refine = true; // contact transients split into substeps (plant.contact_substeps)
    double refine_length = 2e-5;
    int refine_max = 64;
    int newton_iterations = 12;
    double newton_tol = 1e-9;
    Mat A, Ap, Apt;   // 17 x 13 (standard map, the plant model's map) and Ap^T
    Vec unscale;      // S^-1 per full coordinate
    Mat unscale2;     // outer(unscale, unscale)
    std::array<int, 2> foot_ids{};
    double foot_radius = 0.0, travel_radius = 0.0;
    int yaw_q = 0;    // the boom yaw's index in q (the terrain's travel is unwrapped about it)
    int cw_frame = -1; // counterweight frame, -1 when the counterweight is not a force
    Vec3 cw_force = Vec3::Zero();
    Mat stop_rows;    // n_stops x 13
    Vec stop_lower, stop_upper;
    double stop_stiffness = 0.0, stop_vmax = 1.0, max_penetration = 0.0;
    GroundParams ground;
    Terrain terrain;
    int actuator_kind = ACT_NONE;
    Mat ideal_map;    // nv x 6
    SeaParams sea;

    // ---------------------------------------------------------------- stepping
    // Advance q, v, a_prev (13 each, in place: a_prev is the last step's mean acceleration dv/dt,
    // the midpoint scheme's predictor), time, the feet's contacts and the actuator state by n
    // steps of dt under the held command (6). Stops at the first failing step.
    StepResult step_n(
      double * q, double * v, double * a_prev, double & time, FootContact * feet,
      SeaState sea_state, const double * command, int n, double dt,
      const ExternalForces * external);

    // call after setting A, Ap: the nonzeros of Ap's columns, for the projections
    void prepare_projection();
    // call after changing the SEA parameters or unscale (the step caches their scaled K and D0)
    void reset_caches();

    // the last step's per-foot report and stop penetrations (Plant.last)
    std::array<FootReport, 2> last_feet;
    bool last_stops_touched = false;
    Vec last_stop_penetration;

    // hard-stop law on its own (Plant._stops): tau, kd, dd, pen
    void stops(const Vec & qi, const Vec & vi, Vec & tau, Vec & kd, Vec & dd, Vec & pen) const;

  private:
    StepResult step_once(
      double * q, double * v, double * a_prev, double & time, FootContact * feet,
      SeaState sea_state, const double * command, double dt, const ExternalForces * external,
      bool refine_now);
    // Plant._solve_contacts: d.dv from d.lhs_r, d.rhs and the feet; updates the contact states
    void solve_contacts(FootContact * feet, double dt, double share);

    // Ap^T X Ap and Ap^T x through the nonzeros of Ap (21 of 17 x 13): the same sums as the
    // dense products, without the zeros
    void project(const Mat & X, Mat & out) const;
    void project(const Vec & x, Vec & out) const;
    using Rows = std::vector<std::vector<std::pair<int, double>>>;
    Rows ap_cols_;          // per column of Ap: (row, value)
    Rows A_rows_, Ap_rows_; // per row of A, Ap: (column, value)
    void lift(const Rows & rows, const Vec & x, Vec & out) const; // A x or Ap x

    struct Dynamics; // Pinocchio model and data, work arrays
    std::unique_ptr<Dynamics> dyn_;
  };

} // namespace atrias_core
