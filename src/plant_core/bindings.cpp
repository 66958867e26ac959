// nanobind module atrias_pin._plant_core (loaded by atrias_pin/compiled_core.py): the compiled plant
// core (see plant_core.hpp) and its force laws, for atrias_pin/sim/compiled.py, and the controller's
// kernels and whole tick, for atrias_pin/control and atrias_pin/model/stance.py (the arguments are
// checked there, not here). Flat outputs are described by their kernels' ``layout`` (named fields,
// layout.hpp), which the Python side reads by name.
#include "control_core.hpp"
#include "estimator_core.hpp"
#include "plant_core.hpp"
#include "running_core.hpp"
#include "stance_core.hpp"
#include "thread_pool.hpp"

#include <nanobind/eigen/dense.h>
#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/array.h>
#include <nanobind/stl/optional.h>
#include <nanobind/stl/string.h>
#include <nanobind/stl/tuple.h>
#include <nanobind/stl/vector.h>
#include <nanobind/stl/pair.h>

#include <atomic>
#include <memory>
#include <optional>

namespace nb = nanobind;
using namespace nb::literals;
using namespace atrias_core;

using Vec1 = nb::ndarray<double, nb::ndim<1>, nb::c_contig, nb::device::cpu>;
using Mat2 = nb::ndarray<double, nb::ndim<2>, nb::c_contig, nb::device::cpu>;
using IVec1 = nb::ndarray<int32_t, nb::ndim<1>, nb::c_contig, nb::device::cpu>;
using BVec1 = nb::ndarray<bool, nb::ndim<1>, nb::c_contig, nb::device::cpu>;
using AnyD = nb::ndarray<double, nb::c_contig, nb::device::cpu>;

namespace
{
  void need(bool ok, const char * what)
  {
    if (!ok)
      throw nb::value_error(what);
  }

  // a kernel's layout for Python: [(name, offset, shape)], shape () for a scalar
  template<size_t N>
  nb::list layout_of(const Field (&fields)[N], int base = 0)
  {
    nb::list out;
    for (const Field & f : fields)
    {
      nb::tuple shape = f.cols > 0 ? nb::make_tuple(f.rows, f.cols)
                                   : (f.rows == 1 ? nb::make_tuple() : nb::make_tuple(f.rows));
      out.append(nb::make_tuple(f.name, base + f.offset, shape));
    }
    return out;
  }

  // one output as a dict by name (scalars as floats, vectors as lists)
  template<size_t N>
  nb::dict dict_of(const Field (&fields)[N], const double * data)
  {
    nb::dict d;
    for (const Field & f : fields)
    {
      if (f.size() == 1 && f.cols == 0)
        d[f.name] = data[f.offset];
      else
        d[f.name] = std::vector<double>(data + f.offset, data + f.offset + f.size());
    }
    return d;
  }

  template<class Array>
  double * data_of(Array & a, size_t size, const char * name)
  {
    if (a.size() != size)
      throw nb::value_error((std::string(name) + ": wrong size").c_str());
    return a.data();
  }


  // a RunningConfig field from the Python dict (KeyError names a missing one)
  nb::handle field(const nb::dict & d, const char * name)
  {
    if (!d.contains(name))
      throw nb::key_error((std::string("RunningControllerCore config: no ") + name).c_str());
    return d[name];
  }
  double fnum(const nb::dict & d, const char * name) { return nb::cast<double>(field(d, name)); }
  int fint(const nb::dict & d, const char * name) { return nb::cast<int>(field(d, name)); }
  bool fbool(const nb::dict & d, const char * name) { return nb::cast<bool>(field(d, name)); }

  RunningConfig running_config(const nb::dict & d)
  {
    RunningConfig c;
#define NUM(x) c.x = fnum(d, #x)
#define INT(x) c.x = fint(d, #x)
#define BOOL(x) c.x = fbool(d, #x)
    BOOL(mode_run); BOOL(start_running); INT(first_primary); NUM(running_velocity_boom); INT(boom_yaw_ch);
    c.motor_ch = nb::cast<std::array<int, N_SEA>>(field(d, "motor_ch"));
    c.segment_ch = nb::cast<std::array<int, N_SEA>>(field(d, "segment_ch"));
    NUM(f_touchdown); NUM(f_loaded); NUM(max_leg_length); NUM(escape_time); NUM(min_stance_time);
    NUM(mass); NUM(gravity); NUM(target_energy); NUM(hop_energy); NUM(integral_gain); NUM(integral_limit);
    BOOL(height_takeoff_foot);
    NUM(running_speed); NUM(acceleration); NUM(hop_time); NUM(speed_tolerance); NUM(running_apex_height);
    INT(switch_strides); BOOL(start_energy_system);
    NUM(hop_apex_height); NUM(hop_desired_speed); NUM(placement_gain);
    NUM(k0); NUM(k_lo); NUM(k_hi); NUM(energy_gain); NUM(energy_sign); NUM(rest_length); NUM(trunk_kp);
    NUM(trunk_target); NUM(trunk_kd); NUM(trunk_inertia); NUM(rotation_limit); NUM(friction_angle);
    BOOL(boom_compensation); NUM(impact_rest_length); NUM(hip_weight); NUM(leg_force_weight); NUM(torque_limit);
    BOOL(feedforward_desired);
    NUM(L_lo); NUM(L_hi); NUM(phi_lo); NUM(phi_hi); NUM(f_lo); NUM(f_hi); NUM(b_lo); NUM(b_hi);
    INT(mirror); BOOL(retraction_paper); NUM(retracted_length); NUM(retraction_lo); NUM(retraction_hi);
    NUM(retraction_delta); NUM(prepare_length); NUM(prepare_time); NUM(min_time_to_apex);
    BOOL(prepare_follow); NUM(prepare_clearance); NUM(prepare_max_length);
    BOOL(feedback_segment);
    {
      auto f = nb::cast<std::array<double, 5>>(field(d, "primary_filter"));
      c.primary_filter = Biquad{f[0], f[1], f[2], f[3], f[4]};
    }
    NUM(lat_kp); NUM(lat_kd); NUM(lat_max); NUM(lat_target);
    c.lateral_ch = nb::cast<std::array<int, 2>>(field(d, "lateral_ch"));
    NUM(ls); NUM(foot_radius);
    c.policy_p = nb::cast<std::vector<double>>(field(d, "policy_p"));
    c.policy_dp = nb::cast<std::vector<double>>(field(d, "policy_dp"));
    c.policy_ddp = nb::cast<std::vector<double>>(field(d, "policy_ddp"));
    NUM(switch_time); NUM(final_angle);
#undef NUM
#undef INT
#undef BOOL
    if (c.first_primary < 0 || c.first_primary > 1 || c.mirror < 0 || c.mirror > 2)
      throw nb::value_error("RunningControllerCore config: first_primary must be 0 or 1, mirror 0, 1 or 2");
    for (int ch : c.motor_ch)
      need(ch >= 0 && ch < N_ENC, "RunningControllerCore config: motor_ch out of range");
    for (int ch : c.segment_ch)
      need(ch >= 0 && ch < N_ENC, "RunningControllerCore config: segment_ch out of range");
    for (int ch : c.lateral_ch)
      need(ch >= 0 && ch < N_ENC, "RunningControllerCore config: lateral_ch out of range");
    need(c.boom_yaw_ch >= 0 && c.boom_yaw_ch < N_ENC, "RunningControllerCore config: boom_yaw_ch out of range");
    return c;
  }

  // contact modes and anchors between the Python arrays and FootContact
  void load_feet(IVec1 & modes, Mat2 & anchors, FootContact * feet)
  {
    need(modes.size() == 2 && anchors.size() == 4, "modes (2) and anchors (2 x 2) expected");
    for (int s = 0; s < 2; ++s)
    {
      feet[s].mode = modes.data()[s];
      feet[s].anchor[0] = anchors.data()[2 * s];
      feet[s].anchor[1] = anchors.data()[2 * s + 1];
    }
  }
  void store_feet(const FootContact * feet, IVec1 & modes, Mat2 & anchors)
  {
    for (int s = 0; s < 2; ++s)
    {
      modes.data()[s] = feet[s].mode;
      anchors.data()[2 * s] = feet[s].anchor[0];
      anchors.data()[2 * s + 1] = feet[s].anchor[1];
    }
  }

  // the last step's Plant.last, flat: per foot force (3), dF_dp (3 x 3, row-major), dF_dv
  // (3 x 3), penetration, terrain height, contact point (3), its velocity (3); then 1.0 when a stop
  // was touched, and the stop penetrations
  constexpr size_t FOOT = 29;
  void fill_report(const PlantCore & c, double * r)
  {
    const size_t m = static_cast<size_t>(c.stop_rows.rows());
    for (int s = 0; s < 2; ++s)
    {
      const FootReport & f = c.last_feet[s];
      double * o = r + s * FOOT;
      for (int i = 0; i < 3; ++i)
      {
        o[i] = f.applied.force[i];
        for (int j = 0; j < 3; ++j)
        {
          o[3 + 3 * i + j] = f.applied.dF_dp(i, j);
          o[12 + 3 * i + j] = f.applied.dF_dv(i, j);
        }
        o[23 + i] = f.point[i];
        o[26 + i] = f.velocity[i];
      }
      o[21] = f.applied.penetration;
      o[22] = f.height;
    }
    r[2 * FOOT] = c.last_stops_touched ? 1.0 : 0.0;
    for (size_t j = 0; j < m; ++j)
      r[2 * FOOT + 1 + j] = c.last_stops_touched ? c.last_stop_penetration[static_cast<long>(j)] : 0.0;
  }

  // A held buffer view of an array a step reads or writes (the buffer protocol: no conversion, no
  // copy). A view keeps its array alive and unresizable until released, with the GIL held. The
  // core keeps the views of the state's arrays from one call to the next (slots in PyCore): a
  // call with the same array objects reuses them, only a new array is looked at again.
  struct Buffer
  {
    Py_buffer view{};
    bool held = false;
    PyObject * obj = nullptr; // the array viewed (view.obj holds the reference)
    double * data = nullptr;
    Buffer() = default;
    Buffer(const Buffer &) = delete;
    Buffer & operator=(const Buffer &) = delete;
    ~Buffer() { release(); }
    void release()
    {
      if (held)
        PyBuffer_Release(&view);
      held = false;
      obj = nullptr;
      data = nullptr;
    }
    // a contiguous float64 vector of `size` (writable unless `read_only`): its data, or null
    double * get(nb::handle h, size_t size, bool read_only = false)
    {
      if (held && h.ptr() == obj && view.shape[0] == static_cast<Py_ssize_t>(size))
        return data;
      release();
      const int flags = PyBUF_STRIDES | PyBUF_FORMAT | (read_only ? 0 : PyBUF_WRITABLE);
      if (PyObject_GetBuffer(h.ptr(), &view, flags) != 0)
      {
        PyErr_Clear();
        return nullptr;
      }
      held = true;
      const char * f = view.format;
      const bool is_double = f != nullptr
                             && ((f[0] == 'd' && f[1] == 0)
                                 || ((f[0] == '<' || f[0] == '=' || f[0] == '@') && f[1] == 'd'
                                     && f[2] == 0));
      if (!is_double || view.itemsize != 8 || view.ndim != 1
          || view.shape[0] != static_cast<Py_ssize_t>(size)
          || (size > 1 && view.strides[0] != 8))
      {
        release();
        return nullptr;
      }
      obj = h.ptr();
      data = static_cast<double *>(view.buf);
      return data;
    }
  };

  // The core as Python sees it: the C++ core plus the Python objects its fast path reuses
  // (the contact-mode strings of atrias_pin.sim.ground, the dictionary and attribute keys), the
  // outcome of the last call and what Plant.last reads (see compiled.py).
  struct PyCore : PlantCore
  {
    explicit PyCore(const std::string & text)
    : PlantCore(text)
    {
    }
    nb::object modes[3];    // "none", "stick", "slip"
    nb::object sides[2];    // "left", "right"
    nb::object sea_keys[4]; // "current", "voltage", "current_command", "motor_torque"
    // attribute names, made once and interned (a lookup by a C string would build the string
    // every call, and CPython's attribute caches work with interned names only)
    static nb::str interned(const char * name)
    {
      return nb::steal<nb::str>(PyUnicode_InternFromString(name));
    }
    nb::str k_q = interned("q"), k_v = interned("v"), k_a_prev = interned("a_prev"),
            k_time = interned("time"), k_contacts = interned("contacts"),
            k_mode = interned("mode"), k_anchor = interned("anchor"),
            k_actuator = interned("actuator"), k_torques = interned("torques");
    StepResult result;      // the last call's outcome
    long generation = 0;    // calls that took a step (Plant.last re-reads the report when it moves)
    nb::object last_command = nb::none(); // the command of the last step (Plant.last["command"])
    std::atomic<bool> busy{false}; // inside a call with the GIL released (one thread per core)
    // the views of the last state's arrays (q, v, a_prev, the feet's anchors, the SEA state)
    Buffer slot_q, slot_v, slot_a, slot_anchor[2], slot_sea[4];
  };

  nb::object new_anchor(double a0, double a1)
  {
    double * buf = new double[2]{a0, a1};
    nb::capsule owner(buf, [](void * p) noexcept { delete[] static_cast<double *>(p); });
    return nb::cast(nb::ndarray<nb::numpy, double, nb::ndim<1>>(buf, {2}, owner));
  }

  nb::object new_report(const PlantCore & c)
  {
    const size_t size = 2 * FOOT + 1 + static_cast<size_t>(c.stop_rows.rows());
    double * buf = new double[size];
    nb::capsule owner(buf, [](void * p) noexcept { delete[] static_cast<double *>(p); });
    fill_report(c, buf);
    return nb::cast(nb::ndarray<nb::numpy, double, nb::ndim<1>>(buf, {size}, owner));
  }

  // A PlantState as the core steps it: pointers into its arrays (held views), the time, the feet;
  // read() fails (false) when an array is not a contiguous float64 one of the right size, and
  // compiled.py then uses its Python path
  struct StateView
  {
    Buffer command; // a new Command every control tick: not kept
    double * qp = nullptr;
    double * vp = nullptr;
    double * ap = nullptr;
    const double * cmd = nullptr;
    double * anchors[2] = {nullptr, nullptr};
    double * seap[4] = {nullptr, nullptr, nullptr, nullptr};
    double time = 0.0;
    nb::object contacts[2];
    FootContact feet[2];

    bool read(PyCore & c, nb::handle state, nb::handle command_obj)
    {
      const size_t nind = static_cast<size_t>(c.A.cols());
      qp = c.slot_q.get(state.attr(c.k_q), nind);
      vp = c.slot_v.get(state.attr(c.k_v), nind);
      ap = c.slot_a.get(state.attr(c.k_a_prev), nind);
      cmd = command.get(command_obj.attr(c.k_torques), 6, /*read_only=*/true);
      if (qp == nullptr || vp == nullptr || ap == nullptr || cmd == nullptr)
        return false;
      time = nb::cast<double>(state.attr(c.k_time));
      nb::object cs = state.attr(c.k_contacts);
      for (int s = 0; s < 2; ++s)
      {
        contacts[s] = cs[c.sides[s]];
        nb::object mode = contacts[s].attr(c.k_mode);
        int code = -1;
        for (int k = 0; k < 3; ++k)
          if (mode.is(c.modes[k]) || mode.equal(c.modes[k]))
          {
            code = k;
            break;
          }
        if (code < 0)
          throw nb::value_error("contact mode: must be 'none', 'stick' or 'slip'");
        feet[s].mode = code;
        feet[s].reanchored = false;
        if (code != NONE)
        {
          anchors[s] = c.slot_anchor[s].get(contacts[s].attr(c.k_anchor), 2);
          if (anchors[s] == nullptr)
            return false;
          feet[s].anchor[0] = anchors[s][0];
          feet[s].anchor[1] = anchors[s][1];
        }
      }
      if (c.actuator_kind == ACT_SEA)
      {
        nb::object act = state.attr(c.k_actuator);
        for (int k = 0; k < 4; ++k)
          if ((seap[k] = c.slot_sea[k].get(act[c.sea_keys[k]], 6)) == nullptr)
            return false;
      }
      return true;
    }

    SeaState sea_state() const
    {
      SeaState st;
      st.current = seap[0];
      st.voltage = seap[1];
      st.current_command = seap[2];
      st.motor_torque = seap[3];
      return st;
    }

    void write(PyCore & c, nb::handle state)
    {
      state.attr(c.k_time) = nb::float_(time);
      for (int s = 0; s < 2; ++s)
      {
        const FootContact & f = feet[s];
        nb::handle contact = contacts[s];
        contact.attr(c.k_mode) = c.modes[f.mode];
        if (f.mode == NONE)
          contact.attr(c.k_anchor) = nb::none();
        else if (!f.reanchored && anchors[s] != nullptr)
        {
          anchors[s][0] = f.anchor[0]; // the reference updates the anchor in place...
          anchors[s][1] = f.anchor[1];
        }
        else
          contact.attr(c.k_anchor) = new_anchor(f.anchor[0], f.anchor[1]); // ...or sets a new one
      }
    }
  };

  // after a call: the outcome, and what Plant.last reads
  void finish(PyCore & c, const StepResult & r, nb::handle command_obj)
  {
    c.result = r;
    if (r.steps > 0)
    {
      ++c.generation;
      c.last_command = nb::borrow(command_obj);
    }
  }

  // one core per thread at a time: a second caller while the GIL is released gets an error
  struct Claim
  {
    PyCore & c;
    explicit Claim(PyCore & core)
    : c(core)
    {
      bool expected = false;
      if (!c.busy.compare_exchange_strong(expected, true))
        throw nb::value_error("this plant is being stepped by another thread: step a plant from "
                              "one thread at a time (each thread its own Plant)");
    }
    ~Claim() { c.busy = false; }
  };
} // namespace

NB_MODULE(_plant_core, m)
{
  m.doc() = "Compiled plant core of atrias_pin (C++ port of atrias_pin.sim.plant.Plant.step; see "
            "atrias_pin/sim/compiled.py)";
  m.attr("PINOCCHIO_BUILT_AGAINST") = ATRIAS_PINOCCHIO_VERSION;

  nb::class_<StanceCore>(m, "StanceCore")
    .def(
      "__init__",
      [](StanceCore * self, const std::string & text, Mat2 A, std::array<int, 5> p_index,
         std::array<int, 2> s_cols, int foot_frame, int root_joint, bool cw, int cw_frame,
         double cw_weight, double R, double ls, int i_front, int i_back, int i_pitch) {
        need(A.ndim() == 2 && A.shape(1) == 5, "A: nv x 5 expected");
        new (self) StanceCore(text, A.data(), p_index.data(), s_cols.data(), foot_frame, root_joint, cw,
                              cw_frame, cw_weight, R, ls, i_front, i_back, i_pitch);
        need(static_cast<int>(A.shape(0)) == self->nv(), "A: nv rows expected");
      },
      "model_text"_a, "A"_a, "p_index"_a, "s_cols"_a, "foot_frame"_a, "root_joint"_a, "cw"_a,
      "cw_frame"_a, "cw_weight"_a, "R"_a, "ls"_a, "i_front"_a, "i_back"_a, "i_pitch"_a)
    .def_prop_ro("nv", &StanceCore::nv)
    .def_prop_ro_static("out_size", [](nb::handle) { return STANCE_OUT; })
    .def_prop_ro_static("layout", [](nb::handle) { return layout_of(STANCE_FIELDS); },
                        "[(name, offset, shape)] of compute's out: StanceTerms' arrays, row-major")
    .def(
      "compute",
      [](StanceCore & c, Vec1 q, Vec1 v, Vec1 out) {
        need(static_cast<int>(q.size()) == c.nv() && static_cast<int>(v.size()) == c.nv(),
             "q, v: nv numbers expected");
        need(out.size() == static_cast<size_t>(STANCE_OUT), "out: 144 numbers expected");
        c.compute(q.data(), v.data(), out.data());
      },
      "q"_a, "v"_a, "out"_a,
      "StanceKernel.terms into out (out_size numbers, named in layout).");

  nb::class_<EstimatorCore>(m, "EstimatorCore")
    .def(nb::init<const std::string &, int, int, int>(), "model_text"_a, "root_joint"_a, "left_foot"_a,
         "right_foot"_a)
    .def_prop_ro("nv", &EstimatorCore::nv)
    .def(
      "compute",
      [](EstimatorCore & c, Vec1 q, Vec1 v, Vec1 out) {
        need(static_cast<int>(q.size()) == c.nv() && static_cast<int>(v.size()) == c.nv(),
             "q, v: nv numbers expected");
        need(out.size() == static_cast<size_t>(ESTIMATOR_OUT), "out: 18 numbers expected");
        c.compute(q.data(), v.data(), out.data());
      },
      "q"_a, "v"_a, "out"_a,
      "StateEstimator's kinematics into out: COM (3), its velocity (3), then per foot (left, right) "
      "its position (3) and velocity (3), world-aligned.");

  nb::class_<SeaLoopCore>(m, "SeaLoopCore")
    .def(
      "__init__",
      [](SeaLoopCore * self, double dt, double torque_limit, bool logistic, bool schedule_measured,
         double torque_threshold, double kp_max, double kd_min, double kd_max, std::vector<double> nodes,
         std::vector<double> table_kp, std::vector<double> table_kd, double feedforward,
         std::array<double, 4> friction_a, std::array<double, 4> friction_k, bool notch_when_unloaded,
         std::array<double, 5> rate, std::array<double, 5> notch) {
        SeaLoopConfig c{dt, torque_limit, logistic, schedule_measured, torque_threshold, kp_max, kd_min,
                        kd_max, std::move(nodes), std::move(table_kp), std::move(table_kd), feedforward,
                        friction_a, friction_k, notch_when_unloaded,
                        Biquad{rate[0], rate[1], rate[2], rate[3], rate[4]},
                        Biquad{notch[0], notch[1], notch[2], notch[3], notch[4]}};
        try
        {
          new (self) SeaLoopCore(c);
        }
        catch (const std::invalid_argument & e)
        {
          throw nb::value_error(e.what());
        }
      },
      "dt"_a, "torque_limit"_a, "logistic"_a, "schedule_measured"_a, "torque_threshold"_a, "kp_max"_a,
      "kd_min"_a, "kd_max"_a, "nodes"_a, "table_kp"_a, "table_kd"_a, "feedforward"_a, "friction_a"_a,
      "friction_k"_a, "notch_when_unloaded"_a, "rate"_a, "notch"_a,
      "SeaTorqueLoop's law for the four SEAs; rate and notch: (b0, b1, b2, a1, a2) of the torque-rate "
      "low-pass and of the notch.")
    .def_prop_ro("started", &SeaLoopCore::started)
    .def_prop_ro_static("out_size", [](nb::handle) { return SEA_LOOP_OUT; })
    .def_prop_ro_static("layout", [](nb::handle) { return layout_of(SEA_LOOP_FIELDS); },
                        "[(name, offset, shape)] of step's out: SeaTorqueLoop.last's arrays")
    .def(
      "reset",
      [](SeaLoopCore & c, Vec1 desired, Vec1 measured) {
        c.reset(data_of(desired, 4, "desired"), data_of(measured, 4, "measured"));
      },
      "desired"_a, "measured"_a)
    .def(
      "step",
      [](SeaLoopCore & c, Vec1 desired, Vec1 measured, Vec1 motor_velocity, std::optional<Vec1> load_acceleration,
         std::optional<Vec1> desired_rate, Vec1 out) {
        const double * la = load_acceleration ? data_of(*load_acceleration, 4, "load_acceleration") : nullptr;
        const double * dr = desired_rate ? data_of(*desired_rate, 4, "desired_rate") : nullptr;
        c.step(data_of(desired, 4, "desired"), data_of(measured, 4, "measured"),
               data_of(motor_velocity, 4, "motor_velocity"), la, dr, data_of(out, SEA_LOOP_OUT, "out"));
      },
      "desired"_a, "measured"_a, "motor_velocity"_a, "load_acceleration"_a.none(), "desired_rate"_a.none(),
      "out"_a.noconvert(),
      "SeaTorqueLoop.step into out: command, kp, kd, rate_measured, rate_desired, load_acceleration "
      "(4 each).");

  nb::class_<SwingPDCore>(m, "SwingPDCore")
    .def(
      "__init__",
      [](SwingPDCore * self, bool ideal, double kp, double kd, double feedforward_inertia,
         std::array<double, 4> friction_a, std::array<double, 4> friction_b, double torque_limit,
         std::array<double, 5> notch, double ref_kp, double ref_kd, double ref_inertia, double dt) {
        SwingPDConfig c{ideal, kp, kd, feedforward_inertia, friction_a, friction_b, torque_limit,
                        Biquad{notch[0], notch[1], notch[2], notch[3], notch[4]}, ref_kp, ref_kd,
                        ref_inertia, dt};
        try
        {
          new (self) SwingPDCore(c);
        }
        catch (const std::invalid_argument & e)
        {
          throw nb::value_error(e.what());
        }
      },
      "ideal"_a, "kp"_a, "kd"_a, "feedforward_inertia"_a, "friction_a"_a, "friction_b"_a, "torque_limit"_a,
      "notch"_a, "ref_kp"_a, "ref_kd"_a, "ref_inertia"_a, "dt"_a,
      "SwingPD's law for the four SEAs; notch: (b0, b1, b2, a1, a2).")
    .def("reset", &SwingPDCore::reset)
    .def(
      "step",
      [](SwingPDCore & c, Vec1 target, Vec1 target_rate, Vec1 target_acceleration, Vec1 angle, Vec1 rate,
         std::optional<BVec1> active, std::optional<AnyD> reference, Vec1 out) {
        need(!active || active->size() == 4, "active: 4 flags expected");
        const bool * act = active ? active->data() : nullptr;
        double * ref = reference ? data_of(*reference, 8, "reference") : nullptr;
        try
        {
          c.step(data_of(target, 4, "target"), data_of(target_rate, 4, "target_rate"),
                 data_of(target_acceleration, 4, "target_acceleration"), data_of(angle, 4, "angle"),
                 data_of(rate, 4, "rate"), act, ref, data_of(out, 4, "out"));
        }
        catch (const std::invalid_argument & e)
        {
          throw nb::value_error(e.what());
        }
      },
      "target"_a, "target_rate"_a, "target_acceleration"_a, "angle"_a, "rate"_a, "active"_a.none(),
      "reference"_a.noconvert().none(), "out"_a.noconvert(),
      "SwingPD.step into out (4 commands); reference: the ideal sources' reference model (2 x 4, "
      "updated in place) or None.");

  nb::class_<StateEstimatorCore>(m, "StateEstimatorCore")
    .def(
      "__init__",
      [](StateEstimatorCore * self, const std::string & text, int root_joint, int left_foot, int right_foot,
         Mat2 A, std::array<int, 13> perm, std::array<int, 4> motor_ch, std::array<int, 4> segment_ch,
         std::array<int, 2> leg_front, std::array<int, 2> leg_back, std::array<int, 2> leg_sea, int pitch_ch,
         std::array<double, 4> k_sea, double R, double ls, double foot_radius, double dt,
         std::array<double, 5> velocity, std::array<double, 5> grf, int samples) {
        need(A.ndim() == 2 && A.shape(1) == 13, "A: nq x 13 expected");
        StateEstimatorConfig c;
        c.A.assign(A.data(), A.data() + A.size());
        c.perm = perm;
        c.motor_ch = motor_ch;
        c.segment_ch = segment_ch;
        c.leg_front = leg_front;
        c.leg_back = leg_back;
        c.leg_sea = leg_sea;
        c.pitch_ch = pitch_ch;
        c.k_sea = k_sea;
        c.R = R;
        c.ls = ls;
        c.foot_radius = foot_radius;
        c.dt = dt;
        c.velocity = Biquad{velocity[0], velocity[1], velocity[2], velocity[3], velocity[4]};
        c.grf = Biquad{grf[0], grf[1], grf[2], grf[3], grf[4]};
        c.samples = samples;
        try
        {
          new (self) StateEstimatorCore(text, root_joint, left_foot, right_foot, c);
        }
        catch (const std::invalid_argument & e)
        {
          throw nb::value_error(e.what());
        }
      },
      "model_text"_a, "root_joint"_a, "left_foot"_a, "right_foot"_a, "A"_a, "perm"_a, "motor_ch"_a,
      "segment_ch"_a, "leg_front"_a, "leg_back"_a, "leg_sea"_a, "pitch_ch"_a, "k_sea"_a, "R"_a, "ls"_a,
      "foot_radius"_a, "dt"_a, "velocity"_a, "grf"_a, "samples"_a,
      "StateEstimator's tick (SEA springs or commanded torques); velocity, grf: (b0, b1, b2, a1, a2) "
      "of the velocity and GRF low-passes; samples: the COM velocity average's window.")
    .def_prop_ro("nq", &StateEstimatorCore::nq)
    .def_prop_ro("out_size", &StateEstimatorCore::out_size)
    .def_prop_ro("started", &StateEstimatorCore::started)
    .def(
      "reset",
      [](StateEstimatorCore & c, Vec1 pos, Vec1 vel, std::optional<Vec1> torques, Vec1 out) {
        const double * t = torques ? data_of(*torques, 4, "torques") : nullptr;
        c.reset(data_of(pos, 13, "positions"), data_of(vel, 13, "velocities"), t,
                data_of(out, c.out_size(), "out"));
      },
      "positions"_a, "velocities"_a, "torques"_a.none(), "out"_a.noconvert())
    .def(
      "update",
      [](StateEstimatorCore & c, Vec1 pos, std::optional<Vec1> torques, Vec1 out) {
        need(c.started(), "StateEstimatorCore: update before reset");
        const double * t = torques ? data_of(*torques, 4, "torques") : nullptr;
        c.update(data_of(pos, 13, "positions"), t, data_of(out, c.out_size(), "out"));
      },
      "positions"_a, "torques"_a.none(), "out"_a.noconvert(),
      "StateEstimator.update's first part into out (see finish).")
    .def_prop_ro(
      "layout",
      [](StateEstimatorCore & c) {
        nb::list out;
        for (const NamedField & f : estimate_layout(c.nq()))
          out.append(nb::make_tuple(f.name, f.offset, f.size));
        return out;
      },
      "[(name, offset, size)] of out: the Estimate's arrays and numbers, then 'left.<name>' and "
      "'right.<name>' of its LegEstimates")
    .def(
      "finish",
      [](StateEstimatorCore & c, Vec1 out) {
        try
        {
          c.finish(data_of(out, c.out_size(), "out"));
        }
        catch (const std::logic_error & e)
        {
          throw nb::value_error(e.what());
        }
      },
      "out"_a.noconvert(),
      "The tick's second part on out, after reset or update; out's fields are named in layout.");


  nb::class_<RunningControllerCore>(m, "RunningControllerCore")
    .def(
      "__init__",
      [](RunningControllerCore * self, nb::dict config, StateEstimatorCore & estimator, StanceCore & left,
         StanceCore & right, SeaLoopCore & sea, SwingPDCore & swing) {
        try
        {
          new (self) RunningControllerCore(running_config(config), estimator, left, right, sea, swing);
        }
        catch (const std::invalid_argument & e)
        {
          throw nb::value_error(e.what());
        }
      },
      "config"_a, "estimator"_a, "left"_a, "right"_a, "sea"_a, "swing"_a, nb::keep_alive<1, 3>(),
      nb::keep_alive<1, 4>(), nb::keep_alive<1, 5>(), nb::keep_alive<1, 6>(), nb::keep_alive<1, 7>(),
      "The running controller's whole tick (RunningController.step's port) on the compiled kernels "
      "given (kept alive; their state is the controller's)")
    .def_prop_ro_static("out_size", [](nb::handle) { return RUN_OUT; })
    .def_prop_ro_static(
      "signal_names",
      [](nb::handle) {
        nb::list names;
        for (const char * n : RUN_SIGNAL_NAMES)
          names.append(n);
        return names;
      },
      "the names of the signals after the 6 commands of step's out")
    .def_prop_ro("started", &RunningControllerCore::started)
    .def(
      "set_policy",
      [](RunningControllerCore & c, nb::dict d) {
        try
        {
          c.set_policy(nb::cast<std::vector<double>>(field(d, "policy_p")),
                       nb::cast<std::vector<double>>(field(d, "policy_dp")),
                       nb::cast<std::vector<double>>(field(d, "policy_ddp")), fnum(d, "switch_time"),
                       fnum(d, "final_angle"));
        }
        catch (const std::invalid_argument & e)
        {
          throw nb::value_error(e.what());
        }
      },
      "policy"_a, "a new polynomial policy (policy_p, policy_dp, policy_ddp, switch_time, final_angle)")
    .def(
      "reset",
      [](RunningControllerCore & c, double t, Vec1 pos) {
        c.reset(t, data_of(pos, N_ENC, "positions"));
      },
      "time"_a, "positions"_a.noconvert())
    .def(
      "step",
      [](RunningControllerCore & c, double t, Vec1 pos, Vec1 out) {
        need(c.started(), "RunningControllerCore: step before reset");
        const double * p = data_of(pos, N_ENC, "positions");
        double * o = data_of(out, RUN_OUT, "out");
        try
        {
          c.step(t, p, o);
        }
        catch (const std::domain_error & e)
        {
          throw nb::value_error(e.what());
        }
      },
      "time"_a, "positions"_a.noconvert(), "out"_a.noconvert(),
      "One tick: out = the 6 commands (ACTUATORS order), then the signals (signal_names)")
    .def("estimate", [](RunningControllerCore & c) { return c.estimate(); },
         "The estimator's last output (StateEstimatorCore's layout)")
    .def(
      "state",
      [](RunningControllerCore & c) {
        const std::vector<double> v = c.state();
        nb::dict d;
        for (int k = 0; k < RUN_STATE; ++k)
          d[RUN_STATE_NAMES[k]] = v[k];
        return d;
      },
      "the tick's state by name (primary, stage, apex_time, energy_offset, target_energy, energy, ...)")
    .def("last_stance",
         [](RunningControllerCore & c) -> nb::object {
           const double * s = c.last_stance();
           if (s == nullptr)
             return nb::none();
           return dict_of(RUN_STANCE_FIELDS, s);
         },
         "the last stance tick's StanceOutput fields by name (None before the first)")
    .def("contact",
         [](RunningControllerCore & c, int side) {
           need(side == 0 || side == 1, "side: 0 (left) or 1 (right)");
           const ContactMachine & m = c.contact(side);
           nb::dict d;
           d["phase"] = m.phase;
           d["entered"] = m.entered;
           d["event"] = m.event;
           d["last_touchdown"] = m.last_touchdown;
           d["last_takeoff"] = m.last_takeoff;
           return d;
         },
         "side"_a, "{phase code, entered, event: this tick's event code or -1 (6: scuff), last_touchdown, "
         "last_takeoff}")
    .def_prop_ro("primary", &RunningControllerCore::primary, "the primary side (0 left, 1 right)")
    .def(
      "phase",
      [](RunningControllerCore & c, int side) {
        need(side == 0 || side == 1, "side: 0 (left) or 1 (right)");
        return c.contact(side).phase;
      },
      "side"_a, "the side's contact phase code (flight 0 ... takeoff 5)")
    .def("events",
         [](RunningControllerCore & c) {
           return std::make_tuple(c.contact(0).event, c.contact(1).event);
         });

  nb::class_<PyCore>(m, "PlantCore")
    .def(nb::init<const std::string &>(), "model_text"_a)
    .def_rw("refine", &PyCore::refine, "split contact transients into substeps (plant.contact_substeps)")
    .def(
      "configure_contact_solve",
      [](PyCore & c, double refine_length, int refine_max, int newton_iterations, double newton_tol) {
        c.refine_length = refine_length;
        c.refine_max = refine_max;
        c.newton_iterations = newton_iterations;
        c.newton_tol = newton_tol;
      },
      "refine_length"_a, "refine_max"_a, "newton_iterations"_a, "newton_tol"_a)
    .def(
      "set_names",
      [](PyCore & c, std::array<nb::object, 3> modes, std::array<nb::object, 2> sides,
         std::array<nb::object, 4> sea_keys) {
        for (int k = 0; k < 3; ++k)
          c.modes[k] = modes[k];
        for (int k = 0; k < 2; ++k)
          c.sides[k] = sides[k];
        for (int k = 0; k < 4; ++k)
          c.sea_keys[k] = sea_keys[k];
      },
      "modes"_a, "sides"_a, "sea_keys"_a)
    .def(
      "step_state",
      [](PyCore & c, nb::handle state, nb::handle command, int n, double dt) -> int {
        // the fast path of compiled.CompiledCore.step: the PlantState and the Command read and
        // written here. Returns -1 when the state's arrays need the Python path (nothing
        // changed), else the outcome's code (0: ok; the rest in last_result)
        need(c.actuator_kind == ACT_IDEAL || c.actuator_kind == ACT_SEA || c.actuator_kind == ACT_NONE,
             "step_state: compiled actuators only");
        Claim claim(c); // before the views: they live in the core
        StateView sv;
        if (!sv.read(c, state, command))
          return -1;
        StepResult r;
        {
          nb::gil_scoped_release release; // no Python between the substeps
          r = c.step_n(sv.qp, sv.vp, sv.ap, sv.time, sv.feet, sv.sea_state(), sv.cmd, n, dt, nullptr);
        }
        sv.write(c, state);
        finish(c, r, command);
        return r.code;
      },
      "state"_a, "command"_a, "n"_a, "dt"_a)
    .def_prop_ro(
      "last_result",
      [](const PyCore & c) {
        return nb::make_tuple(c.result.code, c.result.steps, c.result.stop, c.result.value);
      },
      "the last call's (code, steps, stop, value): code 0 ok, 1 non-finite state, 2 a hard stop "
      "penetrated too far (stop, penetration in rad), 3 a non-finite command (nothing changed)")
    .def_prop_ro("generation", [](const PyCore & c) { return c.generation; },
                 "how many calls took a step (Plant.last re-reads the report when it changes)")
    .def_prop_ro("last_command", [](const PyCore & c) { return c.last_command; })
    .def("last_report", [](const PyCore & c) { return new_report(c); },
         "the last step's Plant.last, flat (see compiled._LastStep)")
    .def_prop_ro("nv", &PlantCore::nv)
    .def_prop_ro("nq", &PlantCore::nq)
    .def(
      "configure_kinematics",
      [](
        PyCore & c, const Mat & A, const Mat & Ap, const Vec & unscale,
        std::array<int, 2> foot_ids, double foot_radius, double travel_radius, int cw_frame,
        const Vec3 & cw_force, bool midpoint) {
        need(A.rows() == c.nv() && Ap.rows() == c.nv() && A.cols() == Ap.cols(), "A, Ap: nv x n");
        need(unscale.size() == c.nv(), "unscale: nv");
        c.A = A;
        c.Ap = Ap;
        c.Apt = Ap.transpose();
        c.unscale = unscale;
        c.unscale2 = unscale * unscale.transpose();
        c.foot_ids = foot_ids;
        c.foot_radius = foot_radius;
        c.travel_radius = travel_radius;
        c.cw_frame = cw_frame;
        c.cw_force = cw_force;
        c.midpoint = midpoint;
        c.prepare_projection();
      },
      "A"_a, "Ap"_a, "unscale"_a, "foot_ids"_a, "foot_radius"_a, "travel_radius"_a, "cw_frame"_a,
      "cw_force"_a, "midpoint"_a)
    .def(
      "configure_ground",
      [](
        PyCore & c, double kn, double vmax, double kt, double vtmax, double mu_stick,
        double mu_slide, double v_limit) {
        c.ground = GroundParams{kn, vmax, kt, vtmax, mu_stick, mu_slide, v_limit};
      },
      "normal_stiffness"_a, "normal_vmax"_a, "tangential_stiffness"_a, "tangential_vmax"_a,
      "mu_stick"_a, "mu_slide"_a, "v_limit"_a)
    .def(
      "configure_stops",
      [](
        PyCore & c, const Mat & rows, const Vec & lower, const Vec & upper, double stiffness,
        double vmax, double max_penetration) {
        need(rows.cols() == c.A.cols() || rows.rows() == 0, "stop rows: m x n");
        need(lower.size() == rows.rows() && upper.size() == rows.rows(), "stop bounds: m");
        c.stop_rows = rows.rows() == 0 ? Mat::Zero(0, c.A.cols()) : rows;
        c.stop_lower = lower;
        c.stop_upper = upper;
        c.stop_stiffness = stiffness;
        c.stop_vmax = vmax;
        c.max_penetration = max_penetration;
      },
      "rows"_a, "lower"_a, "upper"_a, "stiffness"_a, "vmax"_a, "max_penetration"_a)
    .def(
      "configure_terrain",
      [](
        PyCore & c, std::optional<double> flat_height, const std::vector<double> & xs,
        const std::vector<double> & hs, std::optional<double> period) {
        Terrain t;
        if (flat_height)
        {
          t.flat = true;
          t.flat_height = *flat_height;
        }
        else
        {
          need(!xs.empty() && xs.size() == hs.size(), "terrain: x_starts and heights");
          t.flat = false;
          t.xs = xs;
          t.hs = hs;
          t.periodic = period.has_value();
          t.period = period.value_or(0.0);
        }
        c.terrain = t;
      },
      "flat_height"_a.none(), "x_starts"_a, "heights"_a, "period"_a.none())
    .def("terrain_height", [](const PyCore & c, double x) { return c.terrain.height(x); })
    .def(
      "configure_ideal",
      [](PyCore & c, const Mat & map) {
        need(map.rows() == c.nv() && map.cols() == 6, "ideal map: nv x 6");
        c.ideal_map = map;
        c.actuator_kind = ACT_IDEAL;
      },
      "map"_a)
    .def(
      "configure_external", [](PyCore & c) { c.actuator_kind = ACT_EXTERNAL; })
    .def(
      "configure_sea",
      [](
        PyCore & c, std::array<int, 4> rotor_v, std::array<int, 4> rotor_q,
        std::array<int, 4> segment_v, std::array<int, 4> segment_q, std::array<int, 6> out_v,
        std::array<double, 6> R, std::array<double, 6> L, std::array<double, 6> torque_per_amp,
        std::array<double, 6> emf_per_speed, std::array<double, 6> current_limit,
        std::array<double, 4> k, double b, std::array<double, 5> friction, double bandwidth,
        double bus, bool current_mode, const Mat & K, const Mat & D0) {
        need(K.rows() == c.nv() && K.cols() == c.nv() && D0.rows() == c.nv() && D0.cols() == c.nv(),
             "K, D0: nv x nv");
        SeaParams p;
        p.rotor_v = rotor_v;
        p.rotor_q = rotor_q;
        p.segment_v = segment_v;
        p.segment_q = segment_q;
        p.out_v = out_v;
        p.R = R;
        p.L = L;
        p.torque_per_amp = torque_per_amp;
        p.emf_per_speed = emf_per_speed;
        p.current_limit = current_limit;
        p.k = k;
        p.b = b;
        p.brk = friction[0];
        p.cou = friction[1];
        p.visc = friction[2];
        p.ws = friction[3];
        p.wl = friction[4];
        p.bandwidth = bandwidth;
        p.bus = bus;
        p.current_mode = current_mode;
        p.K = K;
        p.D0 = D0;
        c.sea = p;
        c.actuator_kind = ACT_SEA;
        c.reset_caches();
      },
      "rotor_v"_a, "rotor_q"_a, "segment_v"_a, "segment_q"_a, "out_v"_a, "R"_a, "L"_a,
      "torque_per_amp"_a, "emf_per_speed"_a, "current_limit"_a, "k"_a, "b"_a, "friction"_a,
      "bandwidth"_a, "bus"_a, "current_mode"_a, "K"_a, "D0"_a)
    .def(
      "step_n",
      [](
        PyCore & c, Vec1 q, Vec1 v, Vec1 a_prev, double time, IVec1 modes, Mat2 anchors,
        nb::handle command, Vec1 torques, int n, double dt, std::optional<Vec1> current,
        std::optional<Vec1> voltage, std::optional<Vec1> current_command,
        std::optional<Vec1> motor_torque) {
        const size_t nind = static_cast<size_t>(c.A.cols());
        double * qp = data_of(q, nind, "q");
        double * vp = data_of(v, nind, "v");
        double * ap = data_of(a_prev, nind, "a_prev");
        const double * cmd = data_of(torques, 6, "torques");
        FootContact feet[2];
        load_feet(modes, anchors, feet);
        SeaState sea;
        if (c.actuator_kind == ACT_SEA)
        {
          need(current && voltage && current_command && motor_torque, "SEA state arrays");
          sea.current = data_of(*current, 6, "current");
          sea.voltage = data_of(*voltage, 6, "voltage");
          sea.current_command = data_of(*current_command, 6, "current_command");
          sea.motor_torque = data_of(*motor_torque, 6, "motor_torque");
        }
        need(c.actuator_kind != ACT_EXTERNAL, "external actuators: use step_external");
        StepResult r;
        {
          Claim claim(c);
          nb::gil_scoped_release release; // no Python between the substeps
          r = c.step_n(qp, vp, ap, time, feet, sea, cmd, n, dt, nullptr);
        }
        store_feet(feet, modes, anchors);
        finish(c, r, command);
        return nb::make_tuple(r.code, r.steps, r.stop, r.value, time);
      },
      "q"_a.noconvert(), "v"_a.noconvert(), "a_prev"_a.noconvert(), "time"_a, "modes"_a.noconvert(),
      "anchors"_a.noconvert(), "command"_a, "torques"_a, "n"_a, "dt"_a,
      "current"_a.noconvert().none() = nb::none(), "voltage"_a.noconvert().none() = nb::none(),
      "current_command"_a.noconvert().none() = nb::none(),
      "motor_torque"_a.noconvert().none() = nb::none())
    .def(
      "step_external",
      [](
        PyCore & c, Vec1 q, Vec1 v, Vec1 a_prev, double time, IVec1 modes, Mat2 anchors,
        nb::handle command, Vec1 torques, double dt, Vec1 tau, std::optional<Mat2> K,
        std::optional<Mat2> D) {
        const size_t nind = static_cast<size_t>(c.A.cols());
        const size_t nv = static_cast<size_t>(c.nv());
        double * qp = data_of(q, nind, "q");
        double * vp = data_of(v, nind, "v");
        double * ap = data_of(a_prev, nind, "a_prev");
        const double * cmd = data_of(torques, 6, "torques");
        need(c.actuator_kind == ACT_EXTERNAL, "step_external needs configure_external");
        ExternalForces ext;
        ext.tau = data_of(tau, nv, "tau");
        if (K)
          ext.K = data_of(*K, nv * nv, "K");
        if (D)
          ext.D = data_of(*D, nv * nv, "D");
        FootContact feet[2];
        load_feet(modes, anchors, feet);
        StepResult r;
        {
          Claim claim(c);
          nb::gil_scoped_release release;
          r = c.step_n(qp, vp, ap, time, feet, SeaState{}, cmd, 1, dt, &ext);
        }
        store_feet(feet, modes, anchors);
        if (r.code != 4) // 4: nothing changed, the step is to be split
          finish(c, r, command);
        return nb::make_tuple(r.code, r.steps, r.stop, r.value, time);
      },
      "q"_a.noconvert(), "v"_a.noconvert(), "a_prev"_a.noconvert(), "time"_a, "modes"_a.noconvert(),
      "anchors"_a.noconvert(), "command"_a, "torques"_a, "dt"_a, "tau"_a, "K"_a.none(), "D"_a.none())
    .def(
      "stops",
      [](const PyCore & c, const Vec & q, const Vec & v) {
        Vec tau, kd, dd, pen;
        c.stops(q, v, tau, kd, dd, pen);
        return nb::make_tuple(tau, kd, dd, pen);
      },
      "q"_a, "v"_a);

  m.def(
    "step_cores",
    [](nb::list cores, nb::list states, nb::list commands, int n, std::vector<double> dts,
       int threads) {
      // atrias_pin.sim.step_plants (compiled.py checks the arguments and names them): each core
      // steps its own state n times under its command, the cores shared out over `threads`
      // threads of the worker pool with the GIL released
      const size_t m = cores.size();
      need(states.size() == m && commands.size() == m && dts.size() == m,
           "step_cores: one state, command and dt per core");
      need(threads >= 1, "step_cores: threads >= 1");
      std::vector<PyCore *> cs(m);
      std::vector<std::unique_ptr<StateView>> views(m);
      std::vector<std::unique_ptr<Claim>> claims;
      claims.reserve(m);
      for (size_t i = 0; i < m; ++i)
      {
        cs[i] = &nb::cast<PyCore &>(cores[i]);
        need(cs[i]->actuator_kind != ACT_EXTERNAL, "step_cores: compiled actuators only");
        claims.push_back(std::make_unique<Claim>(*cs[i])); // the same core twice fails here
      }
      for (size_t i = 0; i < m; ++i)
      {
        views[i] = std::make_unique<StateView>();
        if (!views[i]->read(*cs[i], states[i], commands[i])) // an array of another layout
          return nb::make_tuple(static_cast<long>(i), nb::none()); // nothing stepped
      }
      std::vector<StepResult> results(m);
      {
        nb::gil_scoped_release release;
        WorkerPool::get().run(threads, m, [&](size_t i) {
          StateView & sv = *views[i];
          results[i] = cs[i]->step_n(sv.qp, sv.vp, sv.ap, sv.time, sv.feet, sv.sea_state(), sv.cmd,
                                     n, dts[i], nullptr);
        });
      }
      claims.clear();
      std::vector<int> codes(m);
      for (size_t i = 0; i < m; ++i)
      {
        views[i]->write(*cs[i], states[i]);
        finish(*cs[i], results[i], commands[i]);
        codes[i] = results[i].code;
      }
      return nb::make_tuple(-1L, codes);
    },
    "cores"_a, "states"_a, "commands"_a, "n"_a, "dts"_a, "threads"_a,
    "Step each core's state n times under its command, on `threads` threads (GIL released): "
    "(-1, the outcome codes; details in each core's last_result), or (i, None) when state i (or "
    "command i) has an array the core cannot view in place (nothing stepped).");

  m.def(
    "drive_current",
    [](
      double i, double i_cmd, double emf, double dt, double R, double L, double wc, double vbus,
      double imax, bool current_mode) {
      return drive_one(i, i_cmd, emf, dt, R, L, wc, vbus, imax, current_mode);
    },
    "i0"_a, "i_cmd"_a, "emf"_a, "dt"_a, "resistance"_a, "inductance"_a, "bandwidth"_a,
    "bus_voltage"_a, "current_limit"_a, "current_mode"_a = true,
    "The exact current of actuators._drive_one: (i_end, i_avg, v_avg, di_avg_demf).");

  m.def(
    "friction_torque",
    [](double w, std::array<double, 5> f) { return friction_one(w, f[0], f[1], f[2], f[3], f[4]); },
    "speed"_a, "friction"_a,
    "SeaActuators._friction_torques for one speed: (tau, dtau/dw); friction = (breakaway, "
    "coulomb, viscous, stribeck speed, linear speed).");

  m.def(
    "contact_force",
    [](
      std::array<double, 7> ground, int mode, std::array<double, 2> anchor, const Vec3 & point,
      const Vec3 & velocity, double ground_height, bool band, std::optional<double> depth,
      double depth_slope, double share) {
      GroundParams g{ground[0], ground[1], ground[2], ground[3], ground[4], ground[5], ground[6]};
      bool excess = false;
      const double dd = depth ? *depth : 0.0;
      const ContactForce cf = contact_force(g, mode, anchor.data(), point, velocity, ground_height,
                                            band, depth ? &dd : nullptr, depth_slope, share, excess);
      return nb::make_tuple(Vec3(cf.force), Mat3(cf.dF_dp), Mat3(cf.dF_dv), cf.penetration, excess);
    },
    "ground"_a, "mode"_a, "anchor"_a, "point"_a, "velocity"_a, "ground_height"_a, "band"_a = false,
    "depth"_a = nb::none(), "depth_slope"_a = 1.0, "share"_a = 1.0,
    "ground.contact_force: (force, dF_dp, dF_dv, penetration, excess); ground = "
    "(k_n, v_max, k_t, v_max_t, mu_stick, mu_slide, v_limit), mode 1/2 = stick/slip.");

  m.def(
    "step_depth", [](double d_start, double d_avg) { return step_depth(d_start, d_avg); },
    "d_start"_a, "d_avg"_a, "ground.step_depth: (mean positive penetration, its slope).");
}
